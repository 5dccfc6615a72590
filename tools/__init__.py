"""Developer tools, run from the checkout (not installed, like ``benchmarks/``).

Each regenerates a shipped file or prints a study; the computing is in the package
(``armcal``), the tools only parse their arguments, print and write:

- ``python -m tools.make_example``: the bundled example dataset (``scenarios/data/example_*``,
  :mod:`armcal.sim.example`);
- ``python -m tools.docs_pictures DIR``: the pictures of ``docs/pictures.md``
  (:mod:`armcal.evaluation.reports.docs_pictures`);
- ``python -m tools.design_suites [DIR]``: the planned scenarios of the design suites
  (``scenarios/planned/``, :mod:`armcal.evaluation.design.suites`);
- ``python -m tools.design_check MODEL N_SEEDS SCENARIO... [--geometry-only]``: plans
  measured as the suites do (:mod:`armcal.evaluation.design.check`);
- ``python -m tools.floor_study [--seeds 1,2,3] [--artifacts] [--json OUT]``: Cramér–Rao
  floors of the model specs (:mod:`armcal.evaluation.design.floors`);
- ``python -m tools.mutate`` (``make mutate``): the mutation check (docs/testing.md).
"""
