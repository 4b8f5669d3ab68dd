"""NEAT through neat-python: its genomes, reproduction, speciation and stagnation, our loop.

`ask` compiles the current generation's genomes to arrays (`genome`), which the evaluator plays
in lockstep as batched numpy networks (`network`) like any population; `tell` hands the fitness
back to neat-python (`evolution.NEATEvolution`, one `Population.run` generation per ask/tell, with
its own `random` state, saved and restored in our checkpoints without pickle).

The `[neat]` section takes neat-python's own key names (see `config.NEAT_DEFAULTS`), or a standard
neat-python INI file (`--neat-config FILE`); either way the resolved values are written out in the
run's `config.toml`, so a resume never needs the file again. Each generation's species sizes go to
`species.csv` (`SPECIES_FILE`), and the champion also to neat-python's JSON network format.
"""

import json
from dataclasses import asdict, dataclass, make_dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from evolve.algorithms.neat import config as neat_config
from evolve.algorithms.neat.evolution import NEATEvolution
from evolve.algorithms.neat.genome import CompiledGenome, compile_genome
from evolve.algorithms.neat.heads import allowed_outputs, neat_head
from evolve.algorithms.neat.representation import CompiledGenomes
from evolve.config.fields import setting
from evolve.core.algorithm import Algorithm, Recorded, Records
from evolve.errors import UsageError

if TYPE_CHECKING:
    from evolve.config import Config, Sources
    from evolve.config.sections import PolicySection
    from evolve.envs import EnvInfo
    from evolve.evaluation import Evaluation

SPECIES_FILE = "species.csv"
SPECIES_COLUMNS = ("generation", "species", "size")

_OWN = {
    "config_file": ("", "a standard neat-python INI file to read instead of these keys"),
    "outputs": (0, "network outputs (0: from the env: 2 for two actions, n for n, k for Box(k))"),
}


def _kind(value: Any) -> Any:
    if isinstance(value, list):
        return tuple[str, ...]
    return type(value)


NEATSettings: Any = make_dataclass(
    "NEATSettings",
    [
        (k, _kind(v), setting(v, doc=f"neat-python's [{neat_config.SECTION_OF[k]}] {k}"))
        for k, v in neat_config.NEAT_DEFAULTS.items()
    ]
    + [
        (
            k,
            type(v),
            setting(
                v,
                low=0 if k == "outputs" else None,
                selected_only=k == "config_file",
                doc=doc,
            ),
        )
        for k, (v, doc) in _OWN.items()
    ],
    frozen=True,
)
NEATSettings.__doc__ = "The `[neat]` section: neat-python's keys, and where the config comes from."


@dataclass
class _Generation:
    """The generation handed out by `ask`, kept until its fitness comes back."""

    generation: int
    genomes: list[Any]
    compiled: list[CompiledGenome]
    species: dict[int, int]  # species key -> members


def _neat_values(settings: Any) -> dict[str, Any]:
    values = {k: v for k, v in asdict(settings).items() if k not in _OWN}
    return {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}


class NEAT(Algorithm[Any]):  # its settings' dataclass is made from neat-python's keys
    """NeuroEvolution of Augmenting Topologies, neat-python's, evaluated by our pool."""

    name = "neat"
    Settings = NEATSettings
    records: ClassVar[Records] = Records(
        columns=("species",), files={SPECIES_FILE: SPECIES_COLUMNS}
    )
    fixed_state_shapes: ClassVar[bool] = False  # genomes grow
    representation: CompiledGenomes

    def __init__(
        self, settings: Any, representation: CompiledGenomes, rng: np.random.Generator
    ) -> None:
        super().__init__(settings, representation, rng)
        self.neat_config = neat_config.config_from_section(
            _neat_values(settings), representation.n_inputs, representation.n_outputs
        )
        self.evolution = NEATEvolution(self.neat_config, seed=int(rng.integers(2**62)))
        self._asked: _Generation | None = None

    @classmethod
    def representation_for(
        cls, settings: Any, policy: "PolicySection", info: "EnvInfo"
    ) -> CompiledGenomes:
        """Compiled genomes of `neat.outputs` outputs, read as actions of the env's space."""
        outputs = settings.outputs or allowed_outputs(info.action_space)[0]
        head = neat_head(info.action_space, outputs, policy.action_std)
        return CompiledGenomes(info.obs_dim, head)

    @classmethod
    def resolve_config(
        cls, settings: Any, config: "Config", info: "EnvInfo", sources: "Sources | None"
    ) -> Any:
        """Build the neat-python config once (checking every key) and write its values back."""
        s = settings
        allowed = allowed_outputs(info.action_space)
        if s.config_file:
            parsed = neat_config.config_from_file(s.config_file, info.obs_dim, allowed, env=info.id)
        else:
            outputs = s.outputs or allowed[0]
            if outputs not in allowed:
                origin = sources.origins.get(("neat", "outputs"), "config") if sources else "config"
                raise UsageError(
                    f"{origin}: neat.outputs = {outputs}: the env {info.id} needs "
                    f"{' or '.join(map(str, allowed))}"
                )
            origins = {
                k: o
                for (sec, k), o in (sources.origins if sources else {}).items()
                if sec == "neat"
            }
            parsed = neat_config.config_from_section(
                _neat_values(s), info.obs_dim, outputs, origins
            )
        values = neat_config.section_values(parsed)
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        outputs = int(parsed.genome_config.num_outputs)
        return replace(s, **values, config_file="", outputs=outputs)

    def _current(self) -> "_Generation":
        generation = self.evolution.generation
        if self._asked is None or self._asked.generation != generation:
            genomes = list(self.evolution.ask().values())
            compiled = [compile_genome(g, self.neat_config) for g in genomes]
            sizes = {sid: len(s.members) for sid, s in self.evolution.species.species.items()}
            self._asked = _Generation(generation, genomes, compiled, sizes)
        return self._asked

    def _evaluated(self) -> "_Generation":
        """The generation `tell` was last told about (or is about to be)."""
        if self._asked is None:
            raise RuntimeError("no generation has been asked for yet")
        return self._asked

    def ask(self) -> list[CompiledGenome]:
        """The current generation's genomes, compiled (the same list until `tell`)."""
        return self._current().compiled

    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """neat-python's reproduction, stagnation and speciation from this generation's fitness."""
        keys = [g.key for g in self._current().genomes]
        self.evolution.tell(dict(zip(keys, fitness.tolist(), strict=True)))

    def record(self, champion: int | None) -> Recorded:
        """Its species: their number, their members (`species.csv`); a new champion's network."""
        asked = self._evaluated()
        generation, sizes = asked.generation, asked.species
        return Recorded(
            values={"species": len(sizes)},
            rows={SPECIES_FILE: [(generation, key, size) for key, size in sorted(sizes.items())]},
            champion_files={} if champion is None else self._network_file(champion),
        )

    def _network_file(self, index: int) -> dict[str, str]:
        """Asked genome `index` in neat-python's JSON network format (`neat.export`)."""
        import neat
        from neat.export import export_network_json

        asked = self._evaluated()
        genome = asked.genomes[index]
        network = neat.nn.FeedForwardNetwork.create(genome, self.neat_config)
        meta = {"genome_key": int(genome.key), "generation": int(asked.generation)}
        exported = json.loads(export_network_json(network, metadata=meta))
        exported["metadata"].pop("created_timestamp", None)  # the same run writes the same file
        return {"champion-network.json": json.dumps(exported, indent=2) + "\n"}

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """neat-python's whole state (genomes, species, indexers, innovations, `random`)."""
        arrays, meta = super().state()
        neat_arrays, neat_meta = self.evolution.state()
        return {**arrays, **{f"neat.{k}": v for k, v in neat_arrays.items()}}, {
            **meta,
            "neat": neat_meta,
        }

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved state."""
        super().restore(arrays, meta)
        self.evolution.restore(
            {k.removeprefix("neat."): v for k, v in arrays.items() if k.startswith("neat.")},
            meta["neat"],
        )
        self._asked = None
