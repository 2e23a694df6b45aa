"""``compare reproduce paper``: the paper's Table 4.1 and Figures 4.1, 5.1, 5.2 rebuilt with this project's pieces.

The run is a fixed list of steps (build two datasets, train six networks on
each, score them, run every planner — A* and Dijkstra included — through the
harness on the test queries into a results store, draw the figures, write
the table).  Each step writes its artefact atomically and then a line in
``steps.json``; a later invocation skips every step already logged whose
artefact still exists, and training steps resume from their last epoch
checkpoint.  Nothing here trains, scores or draws by itself: it calls
:mod:`learned.datasets`, :mod:`learned.training`, :mod:`learned.evaluation`,
:mod:`learned.plots` and :mod:`compare.presentation.figures`.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np

import planners
from compare.execution.ray_cluster import session
from compare.execution.selection import check_executor
from learned.atomic import write_json, write_text
from learned.models import MODELS as LEARNED_MODELS
from learned.progress import Progress
from planners.plan import Status

if TYPE_CHECKING:
    from learned.training import TrainConfig

#: Networks trained on each dataset, in the table's column order: the models of ``learned.models.MODELS`` marked ``in_reproduction``.
MODELS = tuple(model for model, row in LEARNED_MODELS.items() if row.in_reproduction)
CLASSICAL = ("astar", "dijkstra")
SUITES = ("grid", "mars")
#: Map modes of the harness runs per suite: Mars rovers are also scored planning on the perceived map.
HARNESS_MODES = {"grid": ("oracle",), "mars": ("oracle", "perceived")}
#: Seconds per rover query in the harness runs (compare run's default).
HARNESS_BUDGET_S = 5.0
STEP_LOG = "steps.json"
RUN_RECORD = "reproduce.json"

#: The paper's Table 4.1 (its Acc, SR as percent, ET in seconds per epoch); it reports neither variant.
PAPER_TABLE = {
    "grid": {
        "dbcnn": {"Acc1": 93.8, "Acc2": 88.5, "SR1": 94.7, "SR2": 80.2, "ET": 25.0},
        "vin": {"Acc1": 80.3, "Acc2": 80.8, "SR1": 47.5, "SR2": 49.5, "ET": 56.4},
        "resnet": {"Acc1": 83.6, "Acc2": 73.1, "SR1": 40.0, "SR2": 33.8, "ET": 19.9},
        "dcnn": {"Acc1": 80.3, "Acc2": 76.4, "SR1": 39.9, "SR2": 37.5, "ET": 19.2},
    },
    "mars": {
        "dbcnn": {"Acc1": 96.5, "Acc2": 96.5, "SR1": 96.3, "SR2": 92.3, "ET": 53.4},
        "vin": {"Acc1": 93.1, "Acc2": 93.0, "SR1": 83.7, "SR2": 83.8, "ET": 151.6},
        "resnet": {"Acc1": 87.4, "Acc2": 86.1, "SR1": 69.0, "SR2": 67.5, "ET": 41.0},
        "dcnn": {"Acc1": 13.0, "Acc2": 12.7, "SR1": 1.1, "SR2": 1.3, "ET": 40.8},
    },
}

#: The order the networks are trained in on each dataset: the paper's four first, then the variants, so that a
#: reproduction cut short (a long scale on a CPU) already has the networks of the paper's own comparison.
TRAINING_ORDER = tuple(sorted(MODELS, key=lambda model: model not in PAPER_TABLE["grid"]))

SUITE_TITLES = {"grid": "Grid maps", "mars": "Martian images"}


class ReproduceError(ValueError):
    """A reproduction that cannot start or continue as asked (the CLI prints it on one line)."""


@dataclass(frozen=True)
class Scale:
    """Every parameter of one scale of the reproduction (docs/reproduction.md lists them)."""

    name: str
    grid_preset: str
    mars_preset: str
    grid_maps: int
    mars_maps: int
    epochs: int
    vin_iterations: int
    batch_size: int
    lr: float
    lr_decay: float
    l2: float
    #: samples per split scored after each epoch (the curves)
    curve_samples: int
    #: training samples scored for Acc1/SR1 at the end (None: the whole split); Acc2/SR2 use the whole test split
    final_train_samples: int | None
    seed: int = 0
    #: fraction of the training maps held out for validation, and early stopping's patience on it (None: train every epoch)
    validation: float = 0.0
    patience: int | None = None
    #: per-model changes to the hyperparameters above (TrainConfig field -> value), e.g. VIN's optimiser
    recipes: dict[str, dict] = field(default_factory=dict)

    def train_config(self, model: str, device: str) -> TrainConfig:
        """The training run of ``model`` at this scale."""
        from learned.training import TrainConfig

        settings = {"epochs": self.epochs, "batch_size": self.batch_size, "lr": self.lr, "lr_decay": self.lr_decay,
                    "l2": self.l2, "seed": self.seed, "eval_maps": self.curve_samples,
                    "vin_iterations": self.vin_iterations, "validation": self.validation, "patience": self.patience}  # fmt: skip
        return TrainConfig(model=model, device=device, **(settings | self.recipes.get(model, {})))

    def dataset_preset(self, suite: str) -> tuple[str, int]:
        return (self.grid_preset, self.grid_maps) if suite == "grid" else (self.mars_preset, self.mars_maps)


#: Adam at lr 5e-4 for two of the paper's networks, measured on the medium grid maps (docs/reproduction.md,
#: "--scale medium"): faithful DB-CNN stalled near 57 % validation accuracy at the scales' lr 2e-3 and passed 80 %
#: at 5e-4; DCNN (no residual connections) collapsed at 2e-3 within its first epoch to one constant policy
#: (24 % accuracy) and learned at 5e-4.  ResNet learned alike at both rates and keeps 2e-3.
SLOWER_LR = {"dbcnn": {"lr": 5e-4}, "dcnn": {"lr": 5e-4}}

SCALES: dict[str, Scale] = {
    "tiny": Scale("tiny", "tiny-grid16", "tiny-mars64", grid_maps=14, mars_maps=7, epochs=1, vin_iterations=10,
                  batch_size=8, lr=2e-3, lr_decay=1.0, l2=1e-5, curve_samples=4, final_train_samples=None),
    "small": Scale("small", "paper-grid64", "paper-mars128", grid_maps=1400, mars_maps=1400, epochs=8, vin_iterations=80,
                   batch_size=8, lr=2e-3, lr_decay=0.93, l2=1e-5, curve_samples=128, final_train_samples=400,
                   recipes={"vin": {"vin_init": "random"}}),
    "medium": Scale("medium", "paper-grid64", "paper-mars128", grid_maps=4200, mars_maps=2800, epochs=80,
                    vin_iterations=80, batch_size=8, lr=2e-3, lr_decay=0.97, l2=1e-5, curve_samples=256,
                    final_train_samples=1000, validation=0.1, patience=8, recipes=SLOWER_LR),
    "full": Scale("full", "paper-grid64", "paper-mars128", grid_maps=10_000, mars_maps=10_000, epochs=100,
                  vin_iterations=80, batch_size=8, lr=2e-3, lr_decay=0.97, l2=1e-5, curve_samples=256,
                  final_train_samples=2000, recipes=SLOWER_LR),
}  # fmt: skip


# ------------------------------------------------------------------ bookkeeping


class StepLog:
    """``steps.json``: which steps finished, when, and the artefact each left."""

    def __init__(self, out: Path) -> None:
        self.path = out / STEP_LOG
        self.steps: dict[str, dict] = json.loads(self.path.read_text()) if self.path.exists() else {}

    def done(self, name: str, artefact: Path) -> bool:
        return name in self.steps and artefact.exists()

    def finish(self, name: str, artefact: Path, seconds: float) -> None:
        self.steps[name] = {
            "artefact": str(artefact),
            "seconds": round(seconds, 3),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        write_json(self.path, self.steps)


def _check_record(out: Path, scale: Scale) -> None:
    """Refuse to mix scales in one directory; record the scale on first use."""
    path = out / RUN_RECORD
    record = {"format": "roverbench-reproduction", "paper": "DB-CNN, Table 4.1 / Figs. 4.1, 5.1, 5.2", "scale": asdict(scale)}
    if path.exists():
        found = json.loads(path.read_text()).get("scale")
        # a record from before a field was added lacks it: compare the fields it has
        if not found or any(record["scale"].get(name, object()) != value for name, value in found.items()):
            raise ReproduceError(
                f"{out}: holds a reproduction at another scale ({found.get('name') if found else '?'}); use another --out"
            )
        return
    write_json(path, record)


# ------------------------------------------------------------------ steps


def build_dataset_step(scale: Scale, suite: str, directory: Path, workers: int | None, progress: Progress | None = None,
                       executor: str = "local", ray_address: str | None = None) -> Path:  # fmt: skip
    """Build the suite's dataset; a complete one already there (a run killed before logging this step) is reused.

    ``build_dataset`` writes into a scratch directory and renames it when
    complete, so a killed build leaves nothing here that could be mistaken for a dataset.
    """
    from compare.execution.ray_dataset import build_on_ray
    from learned.datasets import build_dataset, preset

    if not (directory / "manifest.json").exists():
        name, maps = scale.dataset_preset(suite)
        config = preset(name, maps=maps, seed=scale.seed)
        if executor == "ray":
            build_on_ray(config, directory, workers=workers, address=ray_address, progress=progress, preset_name=name)
        else:
            build_dataset(config, directory, workers=workers, progress=progress, preset_name=name)
    return directory / "manifest.json"


def train_step(scale: Scale, model: str, dataset: Path, run: Path, device: str, progress: Progress | None = None) -> Path:
    """Train (or continue training) one network to ``scale.epochs`` (or until its validation curve is flat); returns its weights sidecar."""
    from learned import checkpoint
    from learned.training import train

    config = scale.train_config(model, device)
    resume = (run / checkpoint.STATE).exists()
    train(config, dataset, run, resume=resume, progress=progress, command=f"compare reproduce paper --scale {scale.name}")
    return run / "weights.json"


def _trained_network(model: str, run: Path, data, device: str):
    """(network, network config, torch device) of a finished run, loaded as the planners load theirs."""
    from learned.weights import load_network

    return load_network(run / "weights.safetensors", model, data.image_channels, data.cell_px, device)


def evaluate_step(scale: Scale, model: str, dataset: Path, run: Path, device: str, out: Path) -> Path:
    """Acc/SR/%Opt on the train split (Acc1, SR1) and the whole test split (Acc2, SR2), plus ET from the history."""
    from learned.datasets import open_dataset
    from learned.evaluation import evaluate
    from learned.trainset import from_dataset

    data = open_dataset(dataset)
    train_set = from_dataset(data, "train")
    if scale.final_train_samples is not None:
        train_set = train_set.subset(slice(0, scale.final_train_samples))
    test_set = from_dataset(data, "test")
    network, config, torch_device = _trained_network(model, run, test_set, device)
    history = json.loads((run / "metrics.json").read_text())
    scores = {
        "train": evaluate(network, config, train_set, torch_device),
        "test": evaluate(network, config, test_set, torch_device),
    }
    sidecar = json.loads((run / "weights.json").read_text())
    result = {
        "model": model,
        "epochs": len(history),
        "epoch_seconds": float(np.mean([row["epoch_seconds"] for row in history])),
        "device": sidecar["training"]["device"],
        "collapsed": sidecar["training"].get("collapsed"),
        "train": scores["train"],
        "test": scores["test"],
    }
    write_json(out, result)
    return out


def harness_step(dataset: Path, runs: Path, map_mode: str, device: str, workers: int | None, out: Path, executor: str = "local",
                 ray_address: str | None = None, seed: int = 0) -> Path:  # fmt: skip
    """Every planner through ``compare run`` on the dataset's test queries; the store lands beside ``out``.

    The store (``results.sqlite`` in ``out``'s directory) is the harness's own,
    resumable task by task, so ``compare report`` and ``compare export`` read
    it; ``out`` is the summary the table quotes, written once the run is complete.
    """
    from dataclasses import replace

    from compare.execution.runner import RunConfig, Runner, command_line
    from compare.execution.selection import open_executor
    from compare.results.summary import summarize
    from compare.suites.dataset import DatasetSuite

    suite = DatasetSuite(dataset)
    specs = [planners.spec(name) for name in CLASSICAL] + [
        replace(planners.spec(model, weights=str(runs / model / "weights.safetensors")), alias=model) for model in MODELS
    ]
    store_dir = out.parent
    planner_list = ",".join(CLASSICAL) + "," + ",".join(f"{s.name}:weights={s.params['weights']}" for s in specs[2:])
    rovers = (suite.max_rovers,)
    command = command_line(planner_list, str(dataset), suite.max_maps, rovers, seed, HARNESS_BUDGET_S, map_mode, store_dir)
    pool = open_executor(executor, workers, ray_address)
    config = RunConfig(suite, tuple(specs), suite.max_maps, rovers, seed, HARNESS_BUDGET_S, map_mode, pool.workers, store_dir, command,
                       device=device)  # fmt: skip
    with pool:
        outcome = Runner(config, pool).run()
    summary = summarize(outcome.store)
    outcome.store.close()
    k = suite.max_rovers
    result = {"store": str(store_dir / "results.sqlite"), "map_mode": map_mode, "k": k, "maps": suite.max_maps, "planners": {}}
    for spec in specs:
        values = {m: summary.get(spec.label, k, m) for m in ("success_rate", "optimal_rate", "total_ms")}
        result["planners"][spec.label] = {m: (None if e is None else e.value) for m, e in values.items()}
        result["planners"][spec.label]["failed_tasks"] = sum(n for status, n in summary.tasks.get((spec.label, k), {}).items() if status != "done")
    write_json(out, result)
    return out


def curves_step(suite: str, runs: Path, out: Path) -> Path:
    """Fig. 4.1 analogue: every network's loss and accuracy per epoch on one dataset."""
    from learned.plots import plot_histories

    histories = {LEARNED_MODELS[m].label: json.loads((runs / m / "metrics.json").read_text()) for m in MODELS}
    plot_histories(histories, out, f"Training curves on {SUITE_TITLES[suite]} (analogue of the paper's Fig. 4.1)")
    return out


def _test_sample(dataset: Path, index: int = 0):
    from learned.datasets import open_dataset
    from learned.trainset import from_dataset

    test = from_dataset(open_dataset(dataset), "test")
    return test.subset(slice(index, index + 1))


def paths_step(dataset: Path, runs: Path, device: str, out: Path) -> Path:
    """Fig. 5.1 analogue: each network's and A*'s paths from the stored starts of the first test Mars image."""
    import terrain
    from compare.presentation.figures import sample_paths
    from learned.evaluation import greedy_action_maps
    from learned.plots import save_figure
    from learned.rollout import SOLVED, rollout

    sample = _test_sample(dataset)
    cost, goal, starts = sample.cost[0], tuple(int(v) for v in sample.goals[0]), sample.starts[0]
    paths: dict[str, dict] = {}
    solved: dict[str, set[int]] = {}
    for model in MODELS:
        network, config, torch_device = _trained_network(model, runs / model, sample, device)
        result = rollout(cost, greedy_action_maps(network, config, sample, torch_device)[0], goal, starts)
        label = LEARNED_MODELS[model].label
        paths[label] = {k: ("cells", result.path(k)) for k in range(len(starts))}
        solved[label] = {k for k in range(len(starts)) if result.codes[k] == SOLVED}
    plan = planners.make("astar").plan(terrain.Terrain(cost), goal, [tuple(int(v) for v in s) for s in starts])
    paths["A* (true map)"] = {k: ("cells", r.path) for k, r in enumerate(plan.rovers) if len(r.path)}
    solved["A* (true map)"] = {k for k, r in enumerate(plan.rovers) if r.status is Status.SOLVED}
    labels = list(paths)
    # sample_paths reads only the planner order from its summary argument
    figure = sample_paths(SimpleNamespace(planners=labels), {"cost": cost, "image": sample.images[0, 0]}, starts, goal,
                          paths, solved, "Sample paths on a test Mars image (analogue of the paper's Fig. 5.1)")  # fmt: skip
    return save_figure(figure, out)


def value_maps_step(dataset: Path, runs: Path, device: str, out: Path) -> Path:
    """Fig. 5.2 analogue: max-over-actions Q of the networks the paper shows there (and the variants) next to the exact value."""
    import torch

    from compare.presentation.figures import value_maps
    from learned.evaluation import to_device
    from learned.inputs import batch_inputs
    from learned.plots import save_figure

    sample = _test_sample(dataset)
    goal = tuple(int(v) for v in sample.goals[0])
    entries = []
    for model in (m for m in MODELS if LEARNED_MODELS[m].value_map):
        network, config, torch_device = _trained_network(model, runs / model, sample, device)
        x = to_device(batch_inputs(sample.images, sample.goals, sample.cell_px, config.coords), torch_device, config)
        with torch.inference_mode():
            entries.append((LEARNED_MODELS[model].label, network(x)[0].float().cpu().numpy().max(axis=0)))
    arrays = {"cost": sample.cost[0], "image": sample.images[0, 0]}
    return save_figure(value_maps(entries, arrays, goal, "Value maps on a test Mars image (analogue of Fig. 5.2)"), out)


# ------------------------------------------------------------------ table


def _percent(value: float) -> str:
    return f"{100 * value:.1f} %"


def table_markdown(scale: Scale, scores: dict[str, dict[str, dict]]) -> str:
    """Table 4.1 analogue: each cell 'ours (paper)'; then %Opt and strict accuracy."""
    lines = [f"Scale `{scale.name}`; each cell: this run (the paper's Table 4.1 value).", ""]
    lines.append("| dataset | metric | " + " | ".join(LEARNED_MODELS[m].label for m in MODELS) + " |")
    lines.append("|---|---|" + "---:|" * len(MODELS))
    rows = [("Acc1", "train", "accuracy"), ("Acc2", "test", "accuracy"), ("SR1", "train", "success"), ("SR2", "test", "success")]
    for suite in SUITES:
        paper = PAPER_TABLE[suite]
        for metric, split, key in rows:
            cells = []
            for m in MODELS:
                mine = _percent(scores[suite][m][split][key])
                cells.append(f"{mine} ({paper[m][metric]:.1f} %)" if m in paper else mine)
            lines.append(f"| {SUITE_TITLES[suite]} | {metric} | " + " | ".join(cells) + " |")
        cells = [
            f"{scores[suite][m]['epoch_seconds']:.2f} s" + (f" ({paper[m]['ET']:.1f} s)" if m in paper else "") for m in MODELS
        ]
        lines.append(f"| {SUITE_TITLES[suite]} | ET | " + " | ".join(cells) + " |")
        extra = [("%Opt (test)", "optimal"), ("strict Acc2", "strict_accuracy"), ("Acc2, path cells", "path_accuracy"),
                 ("strict Acc2, path cells", "path_strict_accuracy")]  # fmt: skip
        for label, key in extra:
            # evaluations from before the path-cell scores have no value for them
            cells = [_percent(scores[suite][m]["test"][key]) if key in scores[suite][m]["test"] else "-" for m in MODELS]
            lines.append(f"| {SUITE_TITLES[suite]} | {label} | " + " | ".join(cells) + " |")
    collapsed = [f"{LEARNED_MODELS[m].label} ({SUITE_TITLES[s].lower()})" for s in SUITES for m in MODELS if scores[s][m].get("collapsed")]
    if collapsed:
        lines += ["", f"**Collapsed**: {', '.join(collapsed)} gave one action nearly everywhere (its training's kept epoch; "
                  "`learned.training.collapsed`): those columns score a constant policy, not the network's method."]  # fmt: skip
    devices = sorted({scores[s][m]["device"] for s in SUITES for m in MODELS})
    epochs = sorted({scores[s][m]["epochs"] for s in SUITES for m in MODELS})
    lines += ["", f"Trained for {', '.join(map(str, epochs))} epoch(s) on {', '.join(devices)}; "
              f"Acc1/SR1 on {'all' if scale.final_train_samples is None else f'the first {scale.final_train_samples}'} "
              "training samples, Acc2/SR2 on the whole test split; accuracy counts every tied optimal action at every "
              "labelled cell, the path-cell rows only at the cells of the expert paths from the stored starts (the "
              "paper's sampling).", ""]  # fmt: skip
    return "\n".join(lines)


def harness_markdown(harness: dict[str, dict]) -> str:
    """Every planner as ``compare run`` scored it on the test queries, one row per (suite, map mode, planner).

    A* and Dijkstra are the classical reference: exact on the true map; on the
    perceived map their paths are judged on the true one, like every planner's.
    """
    stores = ", ".join(f"`harness/{Path(e['store']).parent.name}/`" for e in harness.values())
    lines = ["", f"Every planner through the harness (`compare run` on the test split, all stored starts of a goal as one "
             f"task of K rovers; stores {stores}, which `compare report` reads):", "",
             "| dataset | map | planner | K | success | %Opt | ms per task, median (setup + K rovers) | failed tasks |",
             "|---|---|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for key, entry in harness.items():
        suite, mode = key.split("/")
        for label, v in entry["planners"].items():
            cells = [_percent(v[m]) if v[m] is not None else "-" for m in ("success_rate", "optimal_rate")]
            ms = f"{v['total_ms']:.2f}" if v["total_ms"] is not None else "-"
            lines.append(f"| {SUITE_TITLES[suite]} | {mode} | {label} | {entry['k']} | {' | '.join(cells)} | {ms} | {v['failed_tasks']} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ orchestration


@dataclass(frozen=True)
class Outcome:
    """What one invocation did."""

    out: Path
    ran: tuple[str, ...]
    skipped: tuple[str, ...]


def reproduce(scale_name: str, out: str | Path, *, device: str = "auto", workers: int | None = None,
              progress: Progress | None = None, say: Callable[[str], None] = lambda text: None, executor: str = "local",
              ray_address: str | None = None) -> Outcome:  # fmt: skip
    """Run (or continue) the whole reproduction at ``scale_name`` in ``out``.

    ``progress`` is told how each dataset build and training run advances;
    ``say`` gets one line as each step starts.

    With ``executor="ray"`` the dataset builds and the harness runs go to Ray
    (one connection for the whole reproduction); training and scoring stay here.
    """
    from learned.planners import check_device

    if scale_name not in SCALES:
        raise ReproduceError(f"unknown scale {scale_name!r}; known: {', '.join(SCALES)}")
    try:
        check_device(device)  # before any step: a device torch refuses would stop the first training, after the datasets
    except ValueError as error:
        raise ReproduceError(str(error)) from None
    check_executor(executor, ray_address)
    with session(ray_address, workers) if executor == "ray" else contextlib.nullcontext():
        return _reproduce(SCALES[scale_name], Path(out), device, workers, progress, say, executor, ray_address)


def _reproduce(scale: Scale, out: Path, device: str, workers: int | None, progress: Progress | None, say: Callable[[str], None],
               executor: str, ray_address: str | None) -> Outcome:  # fmt: skip
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ReproduceError(f"{out}: cannot create the output directory ({error.strerror or error})") from None
    _check_record(out, scale)
    log = StepLog(out)
    ran: list[str] = []
    skipped: list[str] = []

    def step(name: str, artefact: Path, action: Callable[..., Path], *args: object) -> None:
        if log.done(name, artefact):
            skipped.append(name)
            return
        say(f"step {name}")
        started = time.perf_counter()
        action(*args)
        log.finish(name, artefact, time.perf_counter() - started)
        ran.append(name)

    scores: dict[str, dict[str, dict]] = {}
    harness: dict[str, dict] = {}
    for suite in SUITES:
        dataset = out / "datasets" / suite
        runs = out / "runs" / suite
        step(f"dataset/{suite}", dataset / "manifest.json", build_dataset_step, scale, suite, dataset, workers, progress,
             executor, ray_address)  # fmt: skip
        scores[suite] = {}
        for model in TRAINING_ORDER:
            run = runs / model
            step(f"train/{suite}/{model}", run / "weights.json", train_step, scale, model, dataset, run, device, progress)
            result = out / "eval" / suite / f"{model}.json"
            step(f"eval/{suite}/{model}", result, evaluate_step, scale, model, dataset, run, device, result)
            scores[suite][model] = json.loads(result.read_text())
        for mode in HARNESS_MODES[suite]:
            summary = out / "harness" / f"{suite}-{mode}" / "summary.json"
            step(f"harness/{suite}-{mode}", summary, harness_step, dataset, runs, mode, device, workers, summary, executor,
                 ray_address, scale.seed)  # fmt: skip
            harness[f"{suite}/{mode}"] = json.loads(summary.read_text())
        curves = out / "figures" / f"curves-{suite}.png"
        curves.parent.mkdir(parents=True, exist_ok=True)
        step(f"figure/curves-{suite}", curves, curves_step, suite, runs, curves)
    mars, mars_runs = out / "datasets" / "mars", out / "runs" / "mars"
    figure_paths = out / "figures" / "paths-mars.png"
    step("figure/paths-mars", figure_paths, paths_step, mars, mars_runs, device, figure_paths)
    figure_values = out / "figures" / "value-maps-mars.png"
    step("figure/value-maps-mars", figure_values, value_maps_step, mars, mars_runs, device, figure_values)
    table = out / "table.md"

    def write_table() -> Path:
        write_text(table, table_markdown(scale, scores) + harness_markdown(harness))
        return table

    step("table", table, write_table)
    return Outcome(out, tuple(ran), tuple(skipped))
