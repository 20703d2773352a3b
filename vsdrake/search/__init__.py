"""Camera-location search (chapter 4).

- :mod:`~vsdrake.search.space`: the operational space of section 4.3, gridded into nodes;
- :mod:`~vsdrake.search.energy`: the energy cost E(P_a, P_b) of section 4.2.4;
- :mod:`~vsdrake.search.algorithm`: the search of section 4.2 (``CameraSearch``, ``run_search``) and the fields;
- :mod:`~vsdrake.search.environment`: rendered mode (N from images and Algorithm 1);
- :mod:`~vsdrake.search.problem`: one search problem (space, energies, field, configuration);
- :mod:`~vsdrake.search.baselines`: brute force, cheapest-first, greedy, GP-LCB;
- :mod:`~vsdrake.search.analysis`: section 4.4's Fig. 4.16 regimes, Tables 4.2-4.3, baseline tables;
- :mod:`~vsdrake.search.sensitivity`: how far those conclusions hold (calibration row, extra costs, field
  family; confidence intervals; section 4.2.4's tau_delay rule), run by ``tools/search_sensitivity.py``.

The LeafSystems are in :mod:`vsdrake.systems.search`, the diagram in :mod:`vsdrake.diagrams.search`,
stage 1 as a function in :func:`vsdrake.scenarios.camera_location.locate_camera`.
"""
