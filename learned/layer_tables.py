"""Layer tables of the networks, computed from the code: output shape and parameter count of each layer.

``python -m learned.layer_tables`` prints the Markdown tables of docs/models.md
(64x64 grid maps and 128x128-pixel Mars images).
"""

from __future__ import annotations

import numpy as np
import torch

from .inputs import batch_inputs
from .models import MODELS, model_config
from .networks import LayoutAverage, PerceivingVIN, build_network, parameter_count

#: Module paths -> the paper's layer names (Table 3.1); VIN's follow Tamar et al.
PAPER_NAMES = {
    "reprocessing.0": "Conv-00",
    "reprocessing.1": "Pool-00",
    "reprocessing.2": "Conv-01",
    "reprocessing.3": "Pool-01",
    "reprocessing.4": "Pool-01b",
    "branch_one.features.0": "Conv-10",
    "branch_one.features.1": "Pool-10",
    "branch_one.features.2": "Res-11",
    "branch_one.features.3": "Pool-11",
    "branch_one.features.4": "Res-12",
    "branch_one.features.5": "Pool-12",
    "branch_one.features.6": "Res-13",
    "branch_one.features.7": "Pool-13",
    "branch_one.pool": "avg pool (Fc-1's input)",
    "branch_one.fc1": "Fc-1",
    "branch_one.fc2": "Fc-2 (f1)",
    "branch_two.0": "Conv-20",
    "branch_two.1": "Res-21",
    "branch_two.2": "Res-22",
    "branch_two.3": "Res-23",
    "branch_two.4": "Res-24",
    "branch_two.5": "Conv-21 (f2)",
    "context.pool": "Ctx-Pool (1/4 of the grid)",
    "context.features.0": "Ctx-Conv",
    "context.features.1": "Ctx-Res-1",
    "context.features.2": "Ctx-Res-2",
    "context.features.3": "Ctx-Res-3",
    "context.features.4": "Ctx-Res-4",
    "context.features.5": "Ctx-Res-5",
    "context.features.6": "Ctx-Res-6",
    "context.features.7": "Ctx-Res-7",
    "context.features.8": "Ctx-Res-8",
    "context.out": "Ctx-Out (then bilinear up, added to Conv-20)",
    "features.0": "Per-Conv",
    "features.1": "Per-Res-1",
    "features.2": "Per-Res-2",
    "features.3": "Per-Res-3",
    "features.4": "Per-Res-4",
    "out": "Per-Out (obstacle logit, log cost)",
    "fc3": "Fc-3 (Q)",
    "h": "h",
    "downsample": "pool to cells",
    "r": "r",
    "q": "q (x K)",
    "policy": "Q",
}


def layer_rows(
    model: str, image_channels: int, cell_px: int, grid: tuple[int, int]
) -> list[tuple[str, str, tuple[int, ...], int]]:
    """(paper name, layer, output shape without batch, parameters) for each named layer, in forward order."""
    config = model_config(model, image_channels, cell_px)
    network = build_network(config).eval()
    modules = dict(network.named_modules())
    rows: list[tuple[str, str, tuple[int, ...], int]] = []
    seen: set[str] = set()
    hooks = []
    for path, name in PAPER_NAMES.items():
        if path not in modules:
            continue

        def record(module, inputs, output, path=path, name=name):
            if path not in seen:
                seen.add(path)
                label = f"{name} (plain)" if name.startswith("Res-") and type(module).__name__ != "Residual" else name
                rows.append((label, _describe(module), tuple(output.shape[1:]), parameter_count(module)))

        hooks.append(modules[path].register_forward_hook(record))
    h, w = grid[0] * cell_px, grid[1] * cell_px
    x = batch_inputs(np.zeros((1, image_channels, h, w), dtype=np.float32), np.array([[0, 0]]), cell_px, config.coords)
    with torch.inference_mode():
        q = network(torch.from_numpy(x))
    for hook in hooks:
        hook.remove()
    if "fc3" in modules and "fc3" not in seen:  # DB-CNN applies Fc-3's weights itself (see DBCNN.forward)
        fc3 = modules["fc3"]
        rows.append(
            (
                "Fc-3 (Q)",
                f"fully connected {fc3.in_channels} -> 8 per cell, on [f1, f2(cell)]",
                tuple(q.shape[1:]),
                parameter_count(fc3),
            )
        )
    if isinstance(network, PerceivingVIN):  # its planning layers have no module: value iteration on the estimate
        scalars = sum(p.numel() for p in network.parameters(recurse=False))
        rows.append(("VI (x K)", "Bellman-Ford sweep of the move rule on the estimate; Q", tuple(q.shape[1:]), scalars))
    return [row for row in rows if row[1] != "Identity"]


def _describe(module: torch.nn.Module) -> str:
    convs = [m for m in module.modules() if isinstance(m, torch.nn.Conv2d)]
    if isinstance(module, torch.nn.MaxPool2d):
        k, s = module.kernel_size, module.stride
        return f"max pool {k}x{k}, stride {s}"
    if isinstance(module, LayoutAverage):
        side = module.side
        return "global average over all cells" if side == 1 else f"average over a {side}x{side} layout, flattened"
    if isinstance(module, torch.nn.Linear):
        return f"fully connected {module.in_features} -> {module.out_features}"
    if convs:
        conv = convs[0]
        k = conv.kernel_size[0]
        kind = "residual: ReLU(x + conv)" if type(module).__name__ == "Residual" else "conv"
        relu = " + ReLU" if any(isinstance(m, torch.nn.ReLU) for m in module.modules()) else ""
        return f"{kind} {conv.out_channels}@{k}x{k} from {conv.in_channels}{relu}"
    return type(module).__name__


def markdown(model: str, image_channels: int, cell_px: int, grid: tuple[int, int]) -> str:
    config = model_config(model, image_channels, cell_px)
    lines = [
        "| layer | what | output (C, H, W) | parameters |",
        "|---|---|---|---|",
    ]
    for name, what, shape, params in layer_rows(model, image_channels, cell_px, grid):
        lines.append(f"| {name} | {what} | {tuple(shape)} | {params:,} |")
    lines.append(f"| **total** | input {config.in_channels} channels | | **{parameter_count(build_network(config)):,}** |")
    return "\n".join(lines)


def main() -> None:
    for title, channels, cell_px, grid in (
        ("64x64 grid maps", 1, 1, (64, 64)),
        ("128x128-px Mars images (32x32 cells)", 2, 4, (32, 32)),
    ):
        for model in MODELS:
            print(f"#### {model}, {title}\n")
            print(markdown(model, channels, cell_px, grid))
            print()


if __name__ == "__main__":
    main()
