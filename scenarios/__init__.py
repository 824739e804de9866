"""Scenario files: what to run, with which inputs and events, and what to check.

A scenario is a TOML file (see ``scenarios/example.toml``) read with
:func:`.load.load_scenario`, or checked with :func:`.load.validate`, which returns every
problem as ``FILE:LINE: key: message``. Values carry units (``"0.7 MPa"``, ``"400 rpm"``)
and are SI floats once loaded.

The package imports none of its modules, so that the pytest plugin (the ``pytest11``
entry point every pytest run loads) costs nothing; import what you use from its module:

- :mod:`.load`: reading and validating files (``load_scenario``, ``validate``,
  ``validate_text``, ``Problem``);
- :mod:`.files`: which files are scenarios (``is_scenario_file``, ``scenario_files``);
- :mod:`.schema`: the models (``Scenario``, ``Check``); :mod:`.profiles` (input time
  courses); :mod:`.parameters` (plant and controller parameters, from the FMUs'
  variable tables); :mod:`.rules` (cross-field rules); :mod:`.locate` (key-to-line
  locator); :mod:`.signals` (result columns);
- :mod:`.metrics` (pure metric functions) and :mod:`.checks` (``evaluate_check``,
  ``CheckResult``, ``METRICS``);
- :mod:`.runner` (running a scenario: FMUs, slots, master, checks, verdict),
  :mod:`.report` (CSV, MF4, plots, summary, HTML, index, JUnit), :mod:`.sweep`
  (parameter sweeps on Dask);
- :mod:`.validate_cli` (``smartbrake validate``), :mod:`.cli` (``smartbrake run`` and
  ``sweep``), :mod:`.pytest_plugin` and :mod:`.pytest_items` (scenario files as pytest
  items).
"""
