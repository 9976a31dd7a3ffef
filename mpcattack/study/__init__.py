"""What the ``studies/`` scripts are made of: running many attacks, keeping their rows,
summarising them with their uncertainty."""
