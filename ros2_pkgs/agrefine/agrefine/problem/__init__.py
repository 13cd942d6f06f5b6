"""The problem: a problem file (YAML) → a validated :class:`Problem`.

:mod:`~agrefine.problem.loader` reads and validates the file (:func:`load_problem`), with the field
checks and size bounds of :mod:`~agrefine.problem.validation`, the ``reach:``/``refinement:``/
``controller:`` settings of :mod:`~agrefine.problem.settings`, the decomposition into subsystems
(:mod:`~agrefine.problem.decomposition`: ``I^c, I^o, J`` and the derived ``K, L``) and the input grids
``U_i`` (:mod:`~agrefine.problem.input_grid`).
"""
from .loader import FORMAT, Problem, load_problem, problem_from_dict, read_yaml

__all__ = ["Problem", "load_problem", "problem_from_dict", "read_yaml", "FORMAT"]
