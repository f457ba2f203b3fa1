"""Genetic-algorithm search for (kappa_1, L) with pygad, the paper's MATLAB ga knobs mapped.

Mapping (docs/observer.md, "The search"):
- PopulationSize -> pygad sol_per_pop; Generations -> the generation budget; EliteCount ->
  keep_elitism; CrossoverFraction -> the share of non-elite children made by scattered crossover
  (the rest are Gaussian mutation children, as in MATLAB's ga), implemented as a pygad custom
  crossover operator with mutation_type=None; StallGenLimit/TolFun -> the stop test after each
  generation; PopInitRange -> the box (also the search domain, so that a reference optimizer
  sees the same problem); MigrationFraction/MigrationInterval -> an island model emulated
  around pygad (one pygad.GA per island, run in lock step one generation at a time, best
  individuals copied forward around a ring every interval).
- Genes are the box coordinates in [0, 1]: kappa_1 on a log scale, l1 and l2 linear.
- Constraints: a point that violates (51)/(58) ranks below every feasible point (Deb's rule,
  encoded as a penalty offset); selection is by rank, so only the order matters.
- Optional polish: from the GA's best, Nelder-Mead over L with kappa_1 set to its exact best
  value for that L (see observer.best_kappa1), on the same penalised objective and box.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from pshev_dsl.diagnostics import UsageError

from .observer import Box, Evaluation, ObserverProblem, best_kappa1, evaluate, evaluate_batch

INFEASIBLE_OFFSET = 1e30


@dataclass(frozen=True)
class GAOptions:
    """The paper's knobs (MATLAB gaoptimset names in comments); defaults are MATLAB's."""

    population_size: int = 20  # PopulationSize (per island)
    generations: int = 100  # Generations
    stall_generations: int = 50  # StallGenLimit
    function_tolerance: float = 1e-6  # TolFun
    crossover_fraction: float = 0.8  # CrossoverFraction
    elite_count: int = 2  # EliteCount
    islands: int = 1  # number of subpopulations (a vector PopulationSize in MATLAB)
    migration_fraction: float = 0.2  # MigrationFraction
    migration_interval: int = 20  # MigrationInterval
    mutation_scale: float = 1.0  # mutationgaussian Scale (in box units)
    mutation_shrink: float = 1.0  # mutationgaussian Shrink
    seed: int = 0
    polish: bool = True

    def validate(self) -> None:
        ints = {"population size": (self.population_size, 2), "generations": (self.generations, 0),
                "stall generations": (self.stall_generations, 1), "islands": (self.islands, 1),
                "migration interval": (self.migration_interval, 1),
                "elite count": (self.elite_count, 0)}
        for what, (value, least) in ints.items():
            if int(value) != value or value < least:
                raise UsageError(f"{what} must be an integer >= {least}, got {value}")
        if self.elite_count >= self.population_size:
            raise UsageError(f"elite count ({self.elite_count}) must be smaller than the "
                             f"population size ({self.population_size})")
        for what, value in (("crossover fraction", self.crossover_fraction),
                            ("migration fraction", self.migration_fraction)):
            if not 0.0 <= value <= 1.0:
                raise UsageError(f"{what} must lie in [0, 1], got {value}")
        for what, value in (("function tolerance", self.function_tolerance),
                            ("mutation scale", self.mutation_scale),
                            ("mutation shrink", self.mutation_shrink)):
            if not (value >= 0 and math.isfinite(value)):
                raise UsageError(f"{what} must be a non-negative number, got {value}")
        if not 0 <= self.seed < 2 ** 32:
            raise UsageError(f"seed must lie in [0, 2**32), got {self.seed}")


@dataclass(frozen=True)
class GenerationRecord:
    """Convergence history of one generation (all islands together)."""

    generation: int
    best: float  # best fitness (60) among feasible individuals (inf if none)
    mean: float  # mean fitness (60) over the feasible individuals (inf if none)
    feasible_fraction: float


@dataclass(frozen=True)
class SearchResult:
    x: tuple  # (kappa_1, l1, l2) returned (after polish when enabled)
    evaluation: Evaluation
    ga_x: tuple  # the GA's own best before polishing
    ga_fitness: float
    history: tuple  # tuple[GenerationRecord, ...], generation 0 = initial population
    stop_reason: str  # 'generations' | 'stall'
    polished: bool
    evaluations: int


# ---------------------------------------------------------------- encoding
@dataclass(frozen=True)
class Encoding:
    """Genes u in [0, 1]^3 <-> (kappa_1, l1, l2) in the box; kappa_1 on a log scale."""

    box: Box

    def decode(self, U: np.ndarray) -> np.ndarray:
        U = np.clip(np.atleast_2d(np.asarray(U, dtype=float)), 0.0, 1.0)
        (k_lo, k_hi), (a_lo, a_hi), (b_lo, b_hi) = self.box.rows
        k1 = k_lo * (k_hi / k_lo) ** U[:, 0]
        return np.column_stack([k1, a_lo + U[:, 1] * (a_hi - a_lo), b_lo + U[:, 2] * (b_hi - b_lo)])

    def encode(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        (k_lo, k_hi), (a_lo, a_hi), (b_lo, b_hi) = self.box.rows
        u0 = np.log(X[:, 0] / k_lo) / math.log(k_hi / k_lo) if k_hi > k_lo else 0 * X[:, 0]
        u1 = (X[:, 1] - a_lo) / (a_hi - a_lo) if a_hi > a_lo else 0 * X[:, 1]
        u2 = (X[:, 2] - b_lo) / (b_hi - b_lo) if b_hi > b_lo else 0 * X[:, 2]
        return np.clip(np.column_stack([u0, u1, u2]), 0.0, 1.0)


def penalised(problem: ObserverProblem, enc: Encoding, U: np.ndarray) -> np.ndarray:
    """Fitness (60) where feasible; INFEASIBLE_OFFSET * (1 + violation) elsewhere."""
    fitness, violation = evaluate_batch(problem, enc.decode(U))
    return np.where(np.isfinite(fitness), fitness, INFEASIBLE_OFFSET * (1.0 + violation))


# ---------------------------------------------------------------- operators
@dataclass
class _Clock:
    generation: int = 0
    evaluations: int = 0  # rows passed to the fitness function by pygad


def _make_operator(options: GAOptions, clock: _Clock):
    """MATLAB-style reproduction: crossoverscattered children and mutationgaussian children."""

    def reproduce(parents, offspring_size, ga):
        rng = ga.numpy_random_generator
        n_children, n_genes = offspring_size
        n_x = int(round(options.crossover_fraction * n_children))
        out = np.empty(offspring_size)
        p = parents.shape[0]
        for k in range(n_x):
            a, b = parents[(2 * k) % p], parents[(2 * k + 1) % p]
            mask = rng.rand(n_genes) < 0.5
            out[k] = np.where(mask, a, b)
        progress = clock.generation / max(1, options.generations)
        sigma = options.mutation_scale * max(0.0, 1.0 - options.mutation_shrink * progress)
        for k in range(n_x, n_children):
            out[k] = parents[(2 * n_x + k - n_x) % p] + sigma * rng.randn(n_genes)
        return np.clip(out, 0.0, 1.0)

    return reproduce


def _new_island(problem, enc, options, clock, initial, seed):
    import pygad

    def fitness(_ga, solutions, _idx):
        solutions = np.atleast_2d(np.asarray(solutions, dtype=float))
        clock.evaluations += len(solutions)
        return (-penalised(problem, enc, solutions)).tolist()

    return pygad.GA(
        num_generations=1, num_parents_mating=options.population_size,
        fitness_func=fitness, fitness_batch_size=options.population_size,
        initial_population=initial, gene_type=float, parent_selection_type="rank",
        keep_elitism=options.elite_count, keep_parents=0,
        crossover_type=_make_operator(options, clock),
        mutation_type=None, random_seed=seed, suppress_warnings=True)


# ---------------------------------------------------------------- the search
def tune(problem: ObserverProblem, box: Box, options: GAOptions = GAOptions(),
         on_generation: Optional[Callable[[int, float], None]] = None) -> SearchResult:
    """Run the GA (and the optional polish); reproducible for a given options.seed."""
    options.validate()
    enc = Encoding(box)
    clock = _Clock()
    seeds = np.random.SeedSequence(options.seed).generate_state(options.islands + 1)
    rng = np.random.default_rng(int(seeds[0]))
    islands = [_new_island(problem, enc, options, clock,
                           rng.random((options.population_size, 3)), int(seeds[i + 1]))
               for i in range(options.islands)]
    history = [_record(problem, enc, islands, 0)]
    stop_reason = "generations"
    for gen in range(1, options.generations + 1):
        clock.generation = gen - 1
        for ga in islands:
            ga.run()
        if options.islands > 1 and gen % options.migration_interval == 0:
            _migrate(problem, enc, islands, options.migration_fraction)
        history.append(_record(problem, enc, islands, gen))
        if on_generation is not None:
            on_generation(gen, history[-1].best)
        if _stalled(history, options):
            stop_reason = "stall"
            break
    return _finish(problem, enc, islands, options, tuple(history), stop_reason,
                   clock.evaluations)


def _population(islands) -> np.ndarray:
    return np.vstack([np.asarray(ga.population, dtype=float) for ga in islands])


def _record(problem, enc, islands, generation) -> GenerationRecord:
    fitness, _ = evaluate_batch(problem, enc.decode(_population(islands)))
    ok = fitness[np.isfinite(fitness)]
    if ok.size == 0:
        return GenerationRecord(generation, math.inf, math.inf, 0.0)
    return GenerationRecord(generation, float(ok.min()), float(ok.mean()), ok.size / fitness.size)


def _stalled(history, options: GAOptions) -> bool:
    """MATLAB's test: the best improved by at most TolFun (relative) over StallGenLimit gens."""
    s = options.stall_generations
    if len(history) <= s:
        return False
    old, new = history[-1 - s].best, history[-1].best
    if not math.isfinite(new):
        return False
    return old - new <= options.function_tolerance * max(1.0, abs(new))


def _migrate(problem, enc, islands, fraction) -> None:
    """Forward ring migration: island i's best replace island i+1's worst."""
    n = max(1, int(round(fraction * len(islands[0].population))))
    pops = [np.asarray(ga.population, dtype=float).copy() for ga in islands]
    scores = [penalised(problem, enc, p) for p in pops]
    for i, ga in enumerate(islands):
        src = (i - 1) % len(islands)
        best = pops[src][np.argsort(scores[src], kind="stable")[:n]]
        worst = np.argsort(scores[i], kind="stable")[::-1][:n]
        new = pops[i].copy()
        new[worst] = best
        ga.population = new


def _finish(problem, enc, islands, options, history, stop_reason,
            evaluations) -> SearchResult:
    pop = _population(islands)
    scores = penalised(problem, enc, pop)
    best_u = pop[int(np.argmin(scores))]
    ga_score = float(scores.min())
    if ga_score >= INFEASIBLE_OFFSET:
        raise UsageError("the GA found no point satisfying (51) and both LMIs of (58)",
                         notes=("widen the ranges of kappa_1, l1, l2, or raise the population "
                                "size or the number of generations",))
    u = best_u
    if options.polish:
        u, n_polish = _polish(problem, enc, best_u)
        evaluations += n_polish
    x = enc.decode(u)[0]
    return SearchResult(
        x=tuple(float(v) for v in x), evaluation=evaluate(problem, x[0], x[1:]),
        ga_x=tuple(float(v) for v in enc.decode(best_u)[0]), ga_fitness=ga_score,
        history=history, stop_reason=stop_reason, polished=options.polish,
        evaluations=evaluations)


def _polish(problem, enc, u0) -> tuple[np.ndarray, int]:
    """Nelder-Mead over L with kappa_1 chosen exactly (observer.best_kappa1), in the box.

    Keeps u0 when that is not better. Eliminating kappa_1 keeps the search off the wall of
    the second LMI, where a plain simplex on (kappa_1, L) can stall.
    """
    from scipy.optimize import minimize

    def point(v):
        u = enc.encode([[enc.box.kappa_1[0], 0.0, 0.0]])[0]
        u[1:] = np.clip(v, 0.0, 1.0)
        x = enc.decode(u)[0]
        k1 = best_kappa1(problem, x[1:], enc.box.kappa_1)
        if k1 is None:
            return u
        x[0] = k1
        return enc.encode(x)[0]

    def objective(v):
        return float(penalised(problem, enc, point(v))[0])

    res = minimize(objective, np.asarray(u0[1:], dtype=float), method="Nelder-Mead",
                   bounds=[(0.0, 1.0)] * 2,
                   options={"xatol": 1e-13, "fatol": 1e-18, "maxiter": 4000, "maxfev": 8000})
    u = point(res.x)
    if float(penalised(problem, enc, u)[0]) < float(penalised(problem, enc, u0)[0]):
        return u, int(res.nfev)
    return np.asarray(u0, dtype=float), int(res.nfev)
