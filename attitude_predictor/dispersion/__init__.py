"""Monte Carlo dispersion of a scenario on a Dask cluster (``attitude-predictor dispersion``).

:mod:`.schema` parses and draws the scenario's ``dispersions``; :mod:`.chunk` runs one
chunk of samples through the batch path; :mod:`.outcomes` scores them; :mod:`.run`
distributes the chunks; :mod:`.report` writes ``report.json``, ``samples.npz`` and
the plots; :mod:`.cli` is the subcommand.
"""
