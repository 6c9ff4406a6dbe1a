"""Model tuning: the problem (Eq. 3, a MathematicalProgram), its solvers (GA + pattern search,
CMA-ES, BOBYQA), checkpointed evaluation logs, the paper's objective and the tune workflow.

Submodules: :mod:`~scooter_drake.tuning.problem`, :mod:`~scooter_drake.tuning.solvers`,
:mod:`~scooter_drake.tuning.checkpoint`, :mod:`~scooter_drake.tuning.objective`,
:mod:`~scooter_drake.tuning.workflow`. The cost (Eq. 4-9) is :mod:`scooter_drake.evaluation.cost`,
the decision variables :mod:`scooter_drake.parameters`, the executors
:mod:`scooter_drake.executors`. Nothing is imported here, so that a worker process unpickling an
objective imports only what it needs.
"""
