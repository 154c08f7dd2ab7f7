"""Tuning the decoder parameters by Bayesian optimisation (Hetzel et al. 2021, Sect. 4.2)."""
