"""The perturbation series: exponential-polynomial algebra, derivation, compiled kernels."""
