"""Batch robustness studies: grids and Monte Carlo draws over robots and stiffness intervals.

Modules: :mod:`~synth.studies.spec` (study files and cases), :mod:`~synth.studies.runner`
(local process pool, inline or Dask execution, chunked and resumable),
:mod:`~synth.studies.results` (the Parquet results directory), :mod:`~synth.studies.summary`
(counts and decay-rate distribution, a section for ``synth report``) and
:mod:`~synth.studies.figures` (histogram, decay against each varied parameter, width trade-off).

Nothing is imported here, so ``import synth.studies`` is cheap; import the submodules.
"""
