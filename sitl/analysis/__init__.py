"""Analysis of the plant: trim, linearisation in the paper's states, modal analysis, rigid coefficients."""
