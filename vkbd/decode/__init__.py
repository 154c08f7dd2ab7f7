"""Map-based keyboard decoder (Hetzel et al. 2021, Sect. 3.7)."""
