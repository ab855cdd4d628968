"""Reference solutions (NumPy/SciPy oracles: closed-form and semi-analytic profiles, Rayleigh-
Taylor growth rates). They import nothing else of feseg."""
