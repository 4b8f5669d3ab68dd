"""The algorithm contract, for every registered algorithm and for one registered at runtime."""

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

import evolve
from evolve.algorithms.ga import GASettings, GeneticAlgorithm
from evolve.algorithms.random_search import RandomSearch
from evolve.checker import ContractError, check_algorithm
from evolve.config import Config
from evolve.config.fields import setting
from evolve.core import seeding
from evolve.core.algorithm import Algorithm
from evolve.core.registry import ALGORITHMS
from evolve.core.store import CorruptFile
from evolve.errors import UsageError
from evolve.policies.heads import BinaryHead
from evolve.policies.mlp import MLPLayout
from evolve.policies.vectors import ParameterVectors

SMALL = {  # settings for the contract's tiny runs
    "ga": {"ga.pop_size": 10},
    "random": {"random.pop_size": 10},
    "neat": {"neat.pop_size": 10},
    "openai-es": {"openai-es.pop_size": 10},
    "pgpe": {"pgpe.pop_size": 10},
    "ars": {"ars.directions": 4, "ars.top_directions": 2},
    "cma-es": {"cma-es.pop_size": 8},
    "ppo": {"ppo.minibatch_size": 32, "ppo.decay_env_steps": 1000},  # the preset's 256 is more
    # than a tiny run's steps, and its decay runs over a budget the tiny runs do not set
}


def test_contract(algorithm_and_starts, tmp_path):
    """Each start setting: serial = 2 workers in 3 chunks each = resumed from a checkpoint."""
    name, starts = algorithm_and_starts
    overrides = {**SMALL.get(name, {}), "evaluation.starts": starts}
    check_algorithm(ALGORITHMS[name], overrides=overrides, directory=tmp_path)


def vectors(n_inputs=2, hidden=(2,)):
    return ParameterVectors(MLPLayout((n_inputs, *hidden, 1), "tanh", BinaryHead()))


def ga(seed=0, representation=None, **settings):
    rep = representation or vectors()
    return GeneticAlgorithm(GASettings(**settings), rep, seeding.algorithm_generator(seed))


def test_ga_keeps_elites_unchanged_and_breeds_only_from_the_truncated_best():
    algo = ga(representation=vectors(1, ()), pop_size=10, elite=2, truncation=0.2, sigma=0.0)
    population = algo.ask().copy()
    fitness = np.arange(10, dtype=np.float64)
    fitness[9] = np.nan  # failed: never a parent, never an elite
    algo.tell(fitness)
    nxt = algo.ask()
    assert np.array_equal(nxt[0], population[8]) and np.array_equal(nxt[1], population[7])
    parents = {population[8].tobytes(), population[7].tobytes()}
    assert all(row.tobytes() in parents for row in nxt)


def test_ga_tournament_prefers_better_and_crossover_mixes_parents():
    algo = ga(
        seed=3,
        representation=vectors(3, ()),  # 4 parameters
        pop_size=50,
        elite=0,
        selection="tournament",
        tournament_size=5,
        sigma=0.0,
        crossover=1.0,
    )
    population = algo.ask().copy()
    algo.tell(np.arange(50, dtype=np.float64))
    children = algo.ask()
    origin = {(j, v): i for i, row in enumerate(population) for j, v in enumerate(row)}
    parents = [origin[(j, v)] for row in children for j, v in enumerate(row)]
    assert np.mean(parents) > 35  # tournaments of 5 favour the top


def test_ga_improves_on_a_smooth_problem():
    algo = ga(pop_size=40)
    first = best = -np.inf
    for generation in range(30):
        fitness = -np.square(algo.ask() - 0.5).sum(axis=1).astype(np.float64)
        first = fitness.max() if generation == 0 else first
        best = max(best, fitness.max())
        algo.tell(fitness)
    assert best > first


@pytest.mark.parametrize(
    "bad",
    [
        {"elite": 5, "pop_size": 5},
        {"selection": "tournament", "tournament_size": 11, "pop_size": 10},
    ],
)
def test_ga_settings_cross_checks(bad):
    assert GASettings(**bad).check()


def test_truncation_keeps_at_least_one_parent():
    assert GASettings(truncation=0.01, pop_size=10).parents == 1
    assert GASettings(truncation=0.2, pop_size=100).parents == 20
    assert not GASettings(tournament_size=50, pop_size=10).check()  # only checked for tournaments


def test_algorithm_defaults_sit_below_files_and_flags():
    cfg = evolve.make_config(None, {"run.algorithm": "reinforce"})
    assert cfg.policy.hidden == (5,) and cfg.policy.activation == "elu"
    assert cfg.algorithm.discount == 0.95 and cfg.algorithm.learning_rate == 0.01
    cfg = evolve.make_config(None, {"run.algorithm": "reinforce", "evaluation.episodes": 3})
    assert cfg.evaluation.episodes == 3
    assert Config.defaults().policy.hidden == (16,)  # the GA keeps the global default


def test_reinforce_regenerates_the_box_samples_it_took():
    from evolve.envs import describe
    from evolve.envs.lockstep import open_lockstep
    from evolve.evaluation import Evaluation
    from evolve.evaluation.rollout import play
    from evolve.policies import heads

    info = describe("Pendulum-v1")
    head = heads.for_space(info.action_space, 0.3)
    rep = ParameterVectors(MLPLayout((3, 5, 1), "elu", head))
    algo = ALGORITHMS["reinforce"](
        ALGORITHMS["reinforce"].Settings(), rep, seeding.algorithm_generator(0)
    )
    episodes = play(
        rep.actor(algo.ask(), sample_key=77), open_lockstep(info, 20, True), [1, 2], record=True
    )
    recorded = Evaluation(
        np.zeros(1),
        episodes.returns,
        episodes.lengths,
        episodes.failed,
        {},
        episodes.trajectories,
        77,
    )
    obs = np.concatenate([t.obs for t in episodes.trajectories])
    taken = np.concatenate([t.actions for t in episodes.trajectories])
    u = algo._box_samples(recorded, obs)
    np.testing.assert_allclose(head.greedy(u.astype(np.float32)), taken, atol=1e-5)


# --- an algorithm of one's own, registered at runtime ------------------------------------------


@dataclass(frozen=True)
class HillSettings:
    """The `[hill]` section."""

    pop_size: int = setting(8, low=2, doc="mutants of the incumbent per generation")
    sigma: float = setting(0.5, above=0.0, doc="std of the mutations")


class HillClimber(Algorithm):
    """(1 + lambda) hill climbing: mutants of the best so far; the incumbent is the center."""

    name = "hill"
    Settings = HillSettings

    def __init__(self, settings, representation, rng):
        super().__init__(settings, representation, rng)
        self.best = np.zeros(representation.n_params)
        self.best_fitness = -np.inf
        self._mutants = self._draw()

    def _draw(self):
        noise = self.rng.standard_normal((self.settings.pop_size, len(self.best)))
        return (self.best + self.settings.sigma * noise).astype(np.float32)

    def ask(self):
        return self._mutants

    def center(self):
        return self.best.astype(np.float32)[None]

    def tell(self, fitness, evaluation=None):
        valid = np.where(np.isnan(fitness), -np.inf, fitness)
        if valid.max() > self.best_fitness:
            self.best, self.best_fitness = (
                self._mutants[int(valid.argmax())].astype(float),
                valid.max(),
            )
        self._mutants = self._draw()

    def state(self):
        arrays, meta = super().state()
        return {**arrays, "best": self.best, "mutants": self._mutants}, {
            **meta,
            "best_fitness": float(self.best_fitness),
        }

    def restore(self, arrays, meta):
        super().restore(arrays, meta)
        self.best, self._mutants = arrays["best"], arrays["mutants"]
        self.best_fitness = float(meta["best_fitness"])


@pytest.fixture
def hill():
    evolve.register(HillClimber)
    yield HillClimber
    ALGORITHMS.unregister("hill")


def test_an_algorithm_registered_at_runtime_gets_its_section_and_resumes_exactly(hill, tmp_path):
    cfg = evolve.make_config(None, {"run.algorithm": "hill", "hill.sigma": 0.3})
    assert cfg.algorithm == HillSettings(sigma=0.3)
    with pytest.raises(UsageError, match=r"overrides: hill.sigma = -1: must be > 0.0"):
        evolve.make_config(None, {"run.algorithm": "hill", "hill.sigma": -1})
    check_algorithm(hill, directory=tmp_path)  # its runs resume exactly, on any workers


def test_the_center_is_the_champion_and_its_episodes_count(hill, tmp_path):
    overrides = {"run.algorithm": "hill", "run.generations": 3, "run.target": float("inf")}
    run = evolve.run(evolve.make_config(None, overrides), name="h", directory=tmp_path)
    champion = run.champion()
    assert champion(np.zeros(4, dtype=np.float32)) in (0, 1)
    assert run.history["evaluations"][-1] == 3 * (8 + 1)  # 8 mutants and the incumbent


def test_registering_a_non_algorithm_or_a_taken_name_fails():
    with pytest.raises(TypeError):
        evolve.register(object)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="already registered"):
        evolve.register(GeneticAlgorithm)


@pytest.mark.parametrize(
    "name, why",
    [
        ("run", "the config's own [run] section has that name"),
        ("env", "the config's own [env] section has that name"),
        ("evaluation", "the config's own [evaluation] section has that name"),
        ("my algo", "must be a TOML bare key"),
        ("a.b", "must be a TOML bare key"),
        ("", "must be a TOML bare key"),
        (5, "must be a TOML bare key"),
    ],
)
def test_a_name_that_is_a_config_section_or_not_a_toml_key_is_refused(name, why):
    cls = type("Mine", (HillClimber,), {"name": name})
    with pytest.raises(ValueError) as error:
        evolve.register(cls)
    assert str(error.value).startswith(f"Mine.name = {name!r}: {why}")
    assert name not in ALGORITHMS.entries


def test_the_checker_names_a_broken_clause(tmp_path):
    class Forgetful(HillClimber):
        """Does not save its incumbent: a restored copy goes on differently."""

        name = "forgetful"

        def state(self):
            return Algorithm.state(self)

        def restore(self, arrays, meta):
            Algorithm.restore(self, arrays, meta)

    with pytest.raises(ContractError, match="restored"):
        check_algorithm(Forgetful, overrides={"forgetful.pop_size": 4}, directory=tmp_path)
    assert "forgetful" not in ALGORITHMS


class Broken(RandomSearch):
    """Random search with one fault, set by a subclass below."""

    name = "broken"


def _ask_too_narrow(self):
    return self.population[:, :-1]


def _ask_strings(self):
    return np.full(self.population.shape, "a")


def _tell_refusing_nan(self, fitness, evaluation=None):
    if np.isnan(fitness).any():
        raise ValueError("NaN fitness")
    RandomSearch.tell(self, fitness, evaluation)


def _state_with_objects(self):
    arrays, meta = RandomSearch.state(self)
    return {**arrays, "junk": np.array([object()], dtype=object)}, meta


def _nan_center(self):
    return np.full((1, self.n_params), np.nan, dtype=np.float32)


@pytest.mark.parametrize(
    "fault, clause, cause",
    [
        ({"ask": _ask_too_narrow}, "ask() gives a batch its representation accepts", ValueError),
        ({"ask": _ask_strings}, "ask() gives a batch its representation accepts", ValueError),
        ({"tell": _tell_refusing_nan}, "tell() takes failed (NaN) candidates", ValueError),
        ({"state": _state_with_objects}, "state() survives a checkpoint", CorruptFile),
        ({"center": _nan_center}, "center() is None or one finite candidate", None),
        ({"Settings": None}, "Settings is a dataclass, its config section (not None)", None),
    ],
)
def test_a_fault_in_an_algorithm_is_a_contract_error_naming_the_clause(
    tmp_path, fault, clause, cause
):
    cls = type("Faulty", (Broken,), fault)
    with pytest.raises(ContractError) as error:
        check_algorithm(cls, overrides={"broken.pop_size": 4}, directory=tmp_path)
    assert str(error.value).startswith(clause)
    assert (
        (error.value.__cause__ is None)
        if cause is None
        else isinstance(error.value.__cause__, cause)
    )
    assert "broken" not in ALGORITHMS and not list(tmp_path.iterdir())  # before any run


def test_the_checker_refuses_what_is_not_an_algorithm_class():
    for thing in (42, int, "random"):
        with pytest.raises(ContractError) as error:
            check_algorithm(thing)  # type: ignore[arg-type]
        assert str(error.value) == (
            f"the class checked is an evolve.Algorithm subclass (not {thing!r})"
        )


def test_config_replace_validates_like_a_source():
    cfg = Config.defaults()
    with pytest.raises(UsageError, match="ga.sigma = -5.0: must be >= 0.0"):
        cfg.replace("ga", sigma=-5.0)
    with pytest.raises(UsageError, match="unknown key"):
        cfg.replace("ga", sigmaa=0.1)
    with pytest.raises(UsageError, match="elite = 2: must be less than pop_size"):
        cfg.replace("ga", pop_size=2, elite=2)
    assert dataclasses.replace(cfg.algorithm, sigma=0.2) == cfg.replace("ga", sigma=0.2).algorithm
