"""The learned victim model f^ and what plans through it: the features of (Q_in, Q_out), the
SVR avoidance model, its CasADi surrogate, the surrogate's compiled code, and the predictors
(learned or the true victim) that every planner forecasts the victim with."""
