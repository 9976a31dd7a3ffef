"""Learn the victim: Algorithm 1's excitation, the (Q_in, Q_out) dataset and the SVR model."""
