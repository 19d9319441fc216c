"""The paper's experiments re-run, and ``docs/results.md`` with ``docs/figures/*.png``.

Re-runs the experiments of Patil et al. (Sec. VI-VIII: Figs. 5-11, Table I, Sec. VII-B) on
ribbonplan's built-in scenarios, keeps their raw results (one JSON file per experiment, in
``docs/results/``) and writes, from those files only, a report that sets our numbers beside
the paper's. The experiments (``--experiments``; ``--sections`` picks them by report section):

* ``fig5``, ``fig6``, ``fig7`` (section ``figures``): no-obstacle, two-walls, multi-ribbon:
  RRT versus optimized ribbons over ``--seeds`` seeds, the straight initialisation alone
  (Fig. 6b), sequential versus simultaneous optimization (Fig. 7);
* ``table1`` (section ``table1``): Fig. 8 and Table I: 1..6 channels per ribbon on
  ``implant-fig8``, RRT and optimization over ``--seeds`` seeds;
* ``coverage`` and ``baseline`` (section ``coverage``): Sec. VII-B and Fig. 9: tumour coverage
  of the ribbons and of single channels (Garg et al.'s baseline) planned farthest-first and
  nearest-first;
* ``narrow`` and ``slots`` (section ``narrow``, Fig. 10): success of the RRT over
  ``--limit-seeds`` seeds on the narrow passage, and of the pipeline on narrower slots;
* ``homotopy`` and ``multistart`` (section ``homotopy``, Fig. 11): the homotopy classes the
  two ribbons end in, over the same seeds, planned once and with ``plan --starts``;
* ``protocol`` and ``ablation`` (section ``protocol``): the paper's comparison done
  faithfully, ribbons against both single-channel baselines with 1..7 channels per group on
  ``implant-fig8`` and ``implant-crowded`` (``--workers`` processes or a Dask
  ``--scheduler``), and the ablation of the Garg baseline: its budget of total curvature
  lifted, or ten times the iterations.

Each plan is checked with the dense verifier. Lengths are mm, angles rad, times s (wall clock
of the planner's own call, on one pinned core with BLAS threads 1, as the paper reports times
on one core). Run from the repository root::

    .venv/bin/python -m benchmarks.paper                  # everything, rewrites docs/
    .venv/bin/python -m benchmarks.paper --quick --out /tmp/paper   # smoke run, 2 seeds
    .venv/bin/python -m benchmarks.paper --sections table1 coverage
    .venv/bin/python -m benchmarks.paper --from-results docs/results   # no re-run

A run of some experiments rewrites only their raw files; the report is then remade from
every raw file in the folder. The modules, by job: :mod:`.experiments` and :mod:`.protocol`
run the experiments (:mod:`.runs` names them; with :mod:`benchmarks.stages`, the planners
stage by stage, and :mod:`benchmarks.records`, the accessors of their per-ribbon results);
:mod:`.rawfiles` writes and reads the raw files; :mod:`.aggregate` makes numbers of them;
:mod:`.figures` draws; :mod:`.report`, the ``prose_*`` modules and :mod:`.text` write
``results.md``, computing its numbers and tables and filling them into the words of
``templates/<section>.md`` (markdown, one template per paragraph or phrase, read from the
checkout); :mod:`.constants` holds the paper's numbers and the fixed choices.
"""
