"""The four networks of the paper (DB-CNN, VIN, ResNet, DCNN) as fully convolutional PyTorch modules.

Every network maps inputs (B, C_in, H, W) at pixel resolution to Q values
(B, 8, h, w) at planning-cell resolution (h = H / cell_px): one forward pass
gives Q for all 8 actions at every cell, which is what lets many rovers share
one pass.  Where the paper has fully connected layers over a flattened map
(DB-CNN's branch one), global average pooling comes first (``dbcnn``), or an
average over a fixed 4 x 4 layout (``dbcnn-flat``), so any map size works;
docs/models.md lists this and every other choice the paper leaves open.

This module imports torch; import it only where a network is needed.
"""

from __future__ import annotations

import math
from dataclasses import replace

import torch
from torch import nn
from torch.nn import functional as F

from terrain.moves import ACTION_DELTAS, ACTION_LENGTHS, N_ACTIONS

from .models import VALUE_ITERATION_ARCHS, NetworkConfig
from .weights import WeightsFile, load_state


def pool_strides(cell_px: int) -> tuple[int, int, int]:
    """Strides of Pool-00 and Pool-01 (each 1 or 2) and of an extra pool for what remains of ``cell_px``.

    The reprocessing layers shrink the image exactly to the planning grid:
    grid maps (cell_px 1) are not downsampled, Mars images (cell_px 4) are
    downsampled 4x by the two 3x3 stride-2 pools of Table 3.1.
    """
    first = 2 if cell_px % 2 == 0 else 1
    second = 2 if (cell_px // first) % 2 == 0 else 1
    return first, second, cell_px // (first * second)


def _conv(in_ch: int, out_ch: int, kernel: int) -> nn.Module:
    """Stride-1 convolution with "same" zero padding; an even kernel pads one more on the bottom/right."""
    if kernel % 2:
        return nn.Conv2d(in_ch, out_ch, kernel, padding=kernel // 2)
    before, after = kernel // 2 - 1, kernel // 2
    return nn.Sequential(nn.ZeroPad2d((before, after, before, after)), nn.Conv2d(in_ch, out_ch, kernel))


def _pool(stride: int) -> nn.Module:
    """3x3 max pool with padding 1: keeps the size (stride 1) or halves an even size (stride 2)."""
    return nn.MaxPool2d(3, stride=stride, padding=1)


def _downsample(stride: int) -> nn.Module:
    """A reprocessing pool: 3x3 stride 2 where the image must shrink towards the grid, else none.

    A stride-1 max pool would only blur where obstacles are by a cell, which
    the per-cell decisions next to obstacles cannot afford.
    """
    return _pool(stride) if stride > 1 else nn.Identity()


class ConvReLU(nn.Sequential):
    def __init__(self, in_ch: int, out_ch: int, kernel: int) -> None:
        super().__init__(_conv(in_ch, out_ch, kernel), nn.ReLU())


class Residual(nn.Module):
    """A residual convolutional layer of Table 3.1: y = ReLU(x + conv3x3(x)), 20 -> 20 channels."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.conv(x))


class Reprocessing(nn.Sequential):
    """Conv-00 (6@5x5), Pool-00, Conv-01 (12@4x4), Pool-01: filters the image and shrinks it to the grid."""

    def __init__(self, in_ch: int, cell_px: int) -> None:
        first, second, rest = pool_strides(cell_px)
        layers = [ConvReLU(in_ch, 6, 5), _downsample(first), ConvReLU(6, 12, 4), _downsample(second)]
        if rest > 1:
            layers.append(nn.MaxPool2d(rest, stride=rest))
        super().__init__(*layers)


class LayoutAverage(nn.Module):
    """Means of a feature map over a ``side x side`` layout of it: the bins of adaptive average pooling.

    ``side`` 1 is ``F.adaptive_avg_pool2d(x, 1)`` itself.  A larger layout is
    written as two averaging matrices, because some devices (Apple's MPS)
    refuse adaptive pooling where the map's size is not a multiple of the
    layout's; on the CPU both give the same numbers.
    """

    def __init__(self, side: int) -> None:
        super().__init__()
        self.side = side

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.side == 1:
            return F.adaptive_avg_pool2d(x, 1).flatten(1)
        rows, cols = (_bin_means(size, self.side, x) for size in x.shape[-2:])
        return torch.einsum("ih,bchw,jw->bcij", rows, x, cols).flatten(1)


def _bin_means(size: int, side: int, like: torch.Tensor) -> torch.Tensor:
    """(side, size) matrix whose row i averages the cells of bin i: [floor(i size / side), ceil((i + 1) size / side))."""
    bins = torch.arange(side)
    start, end = bins * size // side, -(-(bins + 1) * size // side)
    cells = torch.arange(size)
    member = ((cells >= start[:, None]) & (cells < end[:, None])).to(like.dtype)
    return (member / member.sum(1, keepdim=True)).to(like.device)


class BranchOne(nn.Module):
    """Global features f1 (10 numbers per map): Conv-10, Res-11..13 with Pool-10..13, a pool, Fc-1 (192), Fc-2 (10).

    The pool averages the features over a ``layout x layout`` grid of the map,
    flattened for Fc-1.  ``layout=1`` (``dbcnn``) is a global average: Fc-1
    then learns where the goal is only from what the map's borders add to the
    features near it.  ``layout=4`` (``dbcnn-flat``) follows the paper's
    Fc-1, which reads the flattened Pool-13 output, 4 x 4 on a 64 x 64 map
    after the paper's reprocessing pools; grid maps skip those pools here, so
    Pool-13's 16 x 16 output is averaged to that 4 x 4 layout, on maps of any
    size.
    """

    def __init__(self, layout: int = 1) -> None:
        super().__init__()
        self.features = nn.Sequential(
            ConvReLU(12, 20, 5), _pool(2), Residual(20), _pool(2), Residual(20), _pool(1), Residual(20), _pool(1)
        )
        self.pool = LayoutAverage(layout)
        self.fc1 = nn.Linear(20 * layout * layout, 192)
        self.fc2 = nn.Linear(192, 10)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.fc2(F.relu(self.fc1(self.pool(self.features(x))))))


class BranchTwo(nn.Sequential):
    """Local features f2 (10 per cell): Conv-20, Res-21..24 (or plain convs for DCNN), Conv-21.

    ``context`` (B, 20, h, w), when given, is added to Conv-20's output, so the
    residual layers combine it with the local features (``dbcnn-ctx``).
    """

    def __init__(self, residual: bool = True) -> None:
        middle = [Residual(20) if residual else ConvReLU(20, 20, 3) for _ in range(4)]
        super().__init__(ConvReLU(12, 20, 5), *middle, ConvReLU(20, 10, 3))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        x = self[0](x)
        if context is not None:
            x = x + context
        for layer in list(self)[1:]:
            x = layer(x)
        return x


class ContextBranch(nn.Module):
    """Coarse spatial context for ``dbcnn-ctx``: the reprocessed map at a quarter of the grid, back up to every cell.

    Branch two sees 22 cells across and branch one only 10 numbers per map, so
    neither can tell which way round an obstacle a distant goal lies.  Eight
    3x3 residual layers at 1/4 resolution see 68 cells across (all of a 64x64
    map) for about a fifth of branch two's arithmetic.  The output layer
    starts at zero: an untrained context changes nothing, and weights of
    ``dbcnn-coord`` load into the rest of the network unchanged.
    """

    FACTOR = 4

    def __init__(self, channels: int = 32, layers: int = 8) -> None:
        super().__init__()
        self.pool = nn.MaxPool2d(self.FACTOR, stride=self.FACTOR, ceil_mode=True)
        self.features = nn.Sequential(ConvReLU(12, channels, 3), *[Residual(channels) for _ in range(layers)])
        self.out = nn.Conv2d(channels, 20, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        coarse = self.out(self.features(self.pool(x)))
        return F.interpolate(coarse, size=x.shape[-2:], mode="bilinear", align_corners=False)


class DBCNN(nn.Module):
    """Double-branch CNN: Q(cell) = Fc-3([f1, f2(cell)]), Fc-3 applied per cell as a 1x1 convolution.

    Architecture ``dbcnn-ctx`` feeds branch two a coarse context map as well
    (:class:`ContextBranch`); ``dbcnn-flat`` gives Fc-1 branch one's features
    on a 4 x 4 layout rather than their global average; the paper's layers are
    otherwise unchanged.
    """

    #: Fc-1's input layout (cells per side) for ``dbcnn-flat``: Pool-13's output on a 64 x 64 map.
    FLAT_LAYOUT = 4

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.reprocessing = Reprocessing(config.in_channels, config.cell_px)
        self.branch_one = BranchOne(self.FLAT_LAYOUT if config.arch == "dbcnn-flat" else 1)
        self.branch_two = BranchTwo()
        self.context = ContextBranch() if config.arch == "dbcnn-ctx" else None
        self.fc3 = nn.Conv2d(20, N_ACTIONS, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features = self.reprocessing(x)
        context = self.context(features) if self.context is not None else None
        f1, f2 = self.branch_one(features), self.branch_two(features, context)
        # Fc-3 on [f1, f2(cell)] at every cell, without materialising the broadcast f1:
        # its f1 columns give one offset per map and action, its f2 columns a 1x1 convolution.
        weight = self.fc3.weight.flatten(1)
        per_map = f1 @ weight[:, : f1.shape[1]].T
        per_cell = F.conv2d(f2, self.fc3.weight[:, f1.shape[1] :], self.fc3.bias)
        return per_cell + per_map[:, :, None, None]


class LocalCNN(nn.Module):
    """ResNet (residual=True) and DCNN (residual=False): DB-CNN without branch one; Fc-3 sees f2 only."""

    def __init__(self, config: NetworkConfig, residual: bool) -> None:
        super().__init__()
        self.reprocessing = Reprocessing(config.in_channels, config.cell_px)
        self.branch_two = BranchTwo(residual)
        self.fc3 = nn.Conv2d(10, N_ACTIONS, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc3(self.branch_two(self.reprocessing(x)))


class VIN(nn.Module):
    """Value Iteration Network (Tamar et al. 2016), read out at every cell.

    h: 3x3 conv to ``vin_hidden`` channels; r: 1x1 conv to one reward channel;
    then K times q = conv3x3([r, v]) to ``vin_q_channels`` channels and
    v = max over those channels; Q = 1x1 conv of the last q to the 8 actions
    (the original reads q at the rover's cell through a linear layer; the
    same linear layer applied at every cell gives every rover's Q at once).
    For images with cell_px > 1, h is max-pooled to the planning grid.
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.iterations = config.vin_iterations
        self.h = nn.Conv2d(config.in_channels, config.vin_hidden, 3, padding=1)
        self.downsample = nn.MaxPool2d(config.cell_px) if config.cell_px > 1 else nn.Identity()
        self.r = nn.Conv2d(config.vin_hidden, 1, 1, bias=False)
        self.q = nn.Conv2d(2, config.vin_q_channels, 3, padding=1, bias=False)
        self.policy = nn.Conv2d(config.vin_q_channels, N_ACTIONS, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Measured on the CPU (benchmarks/learned_planners.py): with gradients the
        # rearranged recurrence trains 3x faster; without them the textbook one
        # runs about 2x faster (oneDNN's two-channel convolution, amax).  Both
        # compute the same Q (tests/test_learned_networks.py).
        if torch.is_grad_enabled():
            return self.forward_for_training(x)
        return self.forward_by_definition(x)

    def forward_for_training(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`forward_by_definition` rearranged for a fast backward pass on the CPU."""
        r = self.r(self.downsample(_vin_conv(x, self.h.weight, self.h.bias, padding=1)))
        # q = conv([r, v]) is conv_r(r) + conv_v(v): the reward half is the same
        # in every iteration, so it is computed once, and v starts at 0.  max
        # (not amax) keeps the backward pass a scatter to the winning channel.
        reward_weight, value_weight = self.q.weight[:, :1], self.q.weight[:, 1:].contiguous()
        reward_q = _vin_conv(r, reward_weight, None, padding=1)
        q = reward_q
        for _ in range(self.iterations - 1):
            v = q.max(dim=1, keepdim=True).values
            q = reward_q + _vin_conv(v, value_weight, None, padding=1)
        return self.policy(q)

    def forward_by_definition(self, x: torch.Tensor) -> torch.Tensor:
        """Q as Tamar et al. write VIN: K times q = conv3x3([r, v]), v = max over q's
        channels.  The inference path, and the check and speed baseline of
        :meth:`forward_for_training`."""
        r = self.r(self.downsample(self.h(x)))
        v = torch.zeros_like(r)
        for _ in range(self.iterations):
            q = self.q(torch.cat([r, v], dim=1))
            v = q.amax(dim=1, keepdim=True)
        return self.policy(q)


def run_vin_with(network: nn.Module, config: NetworkConfig, iterations: int) -> NetworkConfig:
    """Make a loaded VIN run ``iterations`` value iterations instead of its trained K; returns the config that says so.

    K bounds how far value travels from the goal (one cell per iteration), so
    it can be changed at inference without retraining: the VIN planner's
    ``iterations`` and ``benchmarks/families.py --vin-iterations`` both come here.
    """
    if config.arch not in VALUE_ITERATION_ARCHS:
        raise ValueError(f"only a VIN has value iterations to set; this network is {config.arch!r}")
    network.iterations = iterations
    return replace(config, vin_iterations=iterations)


def bellman_init(vin: VIN, noise: float = 0.01) -> None:
    """Start VIN's recurrence as value iteration on the 8-connected grid; only the reward is left to learn.

    Channel a of q reads, at the neighbour one move a away, its reward times
    the move's length plus its value: q_a(s) = len_a * r(s + d_a) + v(s + d_a),
    so v = max_a q_a is one Bellman backup.  The two spare q channels copy
    the first two (an all-zero channel would floor v at 0), and the policy
    reads Q_a = q_a.  Gaussian noise of ``noise`` breaks the symmetry.  With
    a random start, value reaches a cell from the goal only once training has
    found this structure itself, which at 64 x 64 with K = 80 it did not.
    """
    if vin.q.out_channels < N_ACTIONS:
        raise ValueError(f"bellman_init needs at least {N_ACTIONS} q channels; this VIN has {vin.q.out_channels}")
    with torch.no_grad():
        q = torch.zeros_like(vin.q.weight)  # (channels, [r, v], 3, 3)
        for action, ((d_row, d_col), length) in enumerate(zip(ACTION_DELTAS.tolist(), ACTION_LENGTHS.tolist())):
            q[action, 0, 1 + d_row, 1 + d_col] = length
            q[action, 1, 1 + d_row, 1 + d_col] = 1.0
        spare = vin.q.out_channels - N_ACTIONS
        q[N_ACTIONS:] = q[torch.arange(spare) % N_ACTIONS]
        policy = torch.zeros_like(vin.policy.weight)  # (8, channels, 1, 1)
        policy[torch.arange(N_ACTIONS), torch.arange(N_ACTIONS)] = 1.0
        vin.q.weight.copy_(q + noise * torch.randn_like(q))
        vin.policy.weight.copy_(policy + noise * torch.randn_like(policy))


def _vin_conv(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, padding: int) -> torch.Tensor:
    """A stride-1 convolution for VIN's few-channel layers, on the CPU by the plain im2col kernel.

    oneDNN's per-call overhead dominates convolutions of 1-2 input channels:
    K = 80 of them forward and backward ran 2.5x faster through
    ``aten.thnn_conv2d`` here (benchmarks/learned_planners.py).  Elsewhere
    (CUDA) the usual ``conv2d`` picks cuDNN.
    """
    if x.device.type != "cpu":
        return F.conv2d(x, weight, bias, padding=padding)
    if torch.is_autocast_enabled("cpu"):  # autocast does not know this op: cast as it would for conv2d
        x = x.to(torch.get_autocast_dtype("cpu"))
    weight, bias = weight.to(x.dtype), None if bias is None else bias.to(x.dtype)
    size = tuple(weight.shape[-2:])
    return torch.ops.aten.thnn_conv2d(x, weight, size, bias, (1, 1), (padding, padding))


class PerceptionCNN(nn.Module):
    """Image -> (obstacle logit, log cost) per planning cell: the learned perception model.

    DB-CNN's reprocessing layers shrink the image to the grid; a 32-channel
    3x3 convolution and four residual layers (receptive field 21 cells at
    grid resolution, the reprocessing's pixels aside) see a crater wall and
    its shadow together; a 1x1 convolution gives the two outputs.  No goal:
    the map it estimates serves every goal.  Each image channel is first
    standardised over the image (zero mean, unit deviation): exposure and sun
    elevation change from image to image, and ``terrain.perceive`` divides
    by the image's spread for the same reason.
    """

    def __init__(self, config: NetworkConfig, channels: int = 32, layers: int = 4) -> None:
        super().__init__()
        self.reprocessing = Reprocessing(config.image_channels, config.cell_px)
        self.features = nn.Sequential(ConvReLU(12, channels, 3), *[Residual(channels) for _ in range(layers)])
        self.out = nn.Conv2d(channels, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # instance_norm refuses a single pixel, whose deviation from its own mean is 0 anyway
        x = F.instance_norm(x, eps=1e-3) if x.shape[-2] * x.shape[-1] > 1 else torch.zeros_like(x)
        return self.out(self.features(self.reprocessing(x)))


#: A cost-to-go no path reaches (in cost units): the value of a cell the iterations have not reached.
UNREACHED = 1e4
#: Where in a 3x3 neighbourhood (row-major) each action's destination s + d_a lies, and the two cells a
#: diagonal move passes (s + (d_row, 0) and s + (0, d_col); a straight move passes its own destination twice).
_DESTINATION = [(1 + d_row) * 3 + (1 + d_col) for d_row, d_col in ACTION_DELTAS.tolist()]
_PASSED = ([(1 + d_row) * 3 + 1 if d_col else (1 + d_row) * 3 + (1 + d_col) for d_row, d_col in ACTION_DELTAS.tolist()],
           [3 + (1 + d_col) if d_row else (1 + d_row) * 3 + (1 + d_col) for d_row, d_col in ACTION_DELTAS.tolist()])
_DIAGONAL = [float(bool(d_row and d_col)) for d_row, d_col in ACTION_DELTAS.tolist()]


def _neighbourhoods(grid: torch.Tensor, fill: float) -> torch.Tensor:
    """(B, 9, h, w): the 3x3 neighbourhood of every cell of ``grid`` (B, 1, h, w), row-major, ``fill`` off the map."""
    b, _, h, w = grid.shape
    return F.unfold(F.pad(grid, (1, 1, 1, 1), value=fill), 3).view(b, 9, h, w)


def at_destinations(grid: torch.Tensor, fill: float) -> torch.Tensor:
    """(B, 8, h, w) from (B, 1, h, w): at each cell s, the value of ``grid`` at s + d_a for every action a; ``fill`` off the map."""
    return _neighbourhoods(grid, fill)[:, _DESTINATION]


def passed_max(grid: torch.Tensor) -> torch.Tensor:
    """(B, 8, h, w): for each diagonal move, the larger value of ``grid`` at the two cells it passes; 0 for straight moves."""
    neighbourhoods = _neighbourhoods(grid, 0.0)
    passed = torch.maximum(neighbourhoods[:, _PASSED[0]], neighbourhoods[:, _PASSED[1]])
    return passed * torch.tensor(_DIAGONAL, dtype=grid.dtype, device=grid.device).view(1, N_ACTIONS, 1, 1)


def cross_max(grid: torch.Tensor) -> torch.Tensor:
    """(B, 1, h, w) the largest value of each cell and its four neighbours, 0 off the map (the doubt of
    :func:`learned.perception.doubt`, ``astar-learned-map`` and ``vin-perception``)."""
    padded = F.pad(grid, (1, 1, 1, 1))
    return torch.stack([grid, padded[..., 1:-1, 2:], padded[..., 1:-1, :-2], padded[..., 2:, 1:-1], padded[..., :-2, 1:-1]]).amax(0)


class PerceivingVIN(PerceptionCNN):
    """``vin-perception``: the perception model's cost estimate, planned on by K value iterations of the move rule.

    The convolutional layers are :class:`PerceptionCNN`'s, under the same
    names, so the ``perception`` weights start it.  From the obstacle
    probability p (0 at the goal, once the doubt is taken) and the log cost l of every cell, a cell
    costs ``max(1, exp l) * (1 + risk * doubt) + price * p`` (doubt: the
    largest p of the cell and its four neighbours, as ``astar-learned-map``
    charges); a move costs its length times the mean of its two cells'
    costs, a diagonal one ``corner_price`` times the larger p of the two
    cells it passes as well (the move rule forbids cutting an obstacle's
    corner); and K Bellman-Ford sweeps from the goal (value 0;
    :data:`UNREACHED` elsewhere) give each cell's cost-to-go v.
    Q_a(s) = -scale * (move cost + v(s + d_a)).  Unlike VIN's, the
    recurrence has no learned weights: it is value iteration, exact on the
    estimated map once K exceeds the longest path's moves, so training
    shapes only the map and the four scalars, learned in log space; their
    defaults were chosen on validation maps (docs/models.md).  The planning
    part runs in fp32 whatever the precision: costs summed over a path need
    more digits than bf16's.
    """

    def __init__(self, config: NetworkConfig, risk: float = 2.0, price: float = 64.0, corner_price: float = 256.0,
                 scale: float = 4.0) -> None:
        super().__init__(config)
        self.image_channels = config.image_channels
        self.cell_px = config.cell_px
        self.iterations = config.vin_iterations
        self.log_risk = nn.Parameter(torch.tensor(float(math.log(risk))))
        self.log_price = nn.Parameter(torch.tensor(float(math.log(price))))
        self.log_corner_price = nn.Parameter(torch.tensor(float(math.log(corner_price))))
        self.log_scale = nn.Parameter(torch.tensor(float(math.log(scale))))
        lengths = torch.tensor(ACTION_LENGTHS, dtype=torch.float32).view(1, N_ACTIONS, 1, 1)
        self.register_buffer("lengths", lengths, persistent=False)  # a constant of the move rule, not a weight

    def estimate(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 2, h, w) obstacle logit and log cost per cell, from the image channels of the policy input ``x``."""
        return super().forward(x[:, : self.image_channels])

    def forward(self, x: torch.Tensor, with_estimate: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        estimate = self.estimate(x)
        goal = F.max_pool2d(x[:, self.image_channels : self.image_channels + 1], self.cell_px) > 0.5
        with torch.autocast(x.device.type, enabled=False):
            q = self.plan(estimate.float(), goal)
        return (q, estimate) if with_estimate else q

    def plan(self, estimate: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Q (B, 8, h, w) by K Bellman-Ford sweeps on the estimated map towards the goal cells ``goal`` (B, 1, h, w).

        The goal is free whatever the estimate says (no price for entering or
        passing it), but its p still counts in its neighbours' doubt, as in
        ``astar-learned-map``, which frees the goal of the estimate it made.
        """
        obstacle = torch.sigmoid(estimate[:, :1])
        cost = estimate[:, 1:].exp().clamp(min=1.0) * (1 + self.log_risk.exp() * cross_max(obstacle))
        obstacle = obstacle.masked_fill(goal, 0.0)  # freed after the doubt, as astar-learned-map frees it
        cost = cost + self.log_price.exp() * obstacle
        corner = self.log_corner_price.exp() * passed_max(obstacle)
        move = self.lengths * (cost + at_destinations(cost, UNREACHED)) / 2 + corner
        value = torch.full_like(cost, UNREACHED).masked_fill(goal, 0.0)
        for _ in range(self.iterations):
            value = torch.minimum(value, (move + at_destinations(value, UNREACHED)).amin(dim=1, keepdim=True))
            value = value.masked_fill(goal, 0.0)
        return -self.log_scale.exp() * (move + at_destinations(value, UNREACHED))


def build_network(config: NetworkConfig) -> nn.Module:
    """A freshly initialised network for ``config`` (seed torch first for repeatable weights)."""
    if config.arch == "perception":
        return PerceptionCNN(config)
    if config.arch == "vin-perception":
        return PerceivingVIN(config)
    if config.arch in ("dbcnn", "dbcnn-ctx", "dbcnn-flat"):
        return DBCNN(config)
    if config.arch == "vin":
        return VIN(config)
    return LocalCNN(config, residual=config.arch == "resnet")


def memory_format(config: NetworkConfig) -> torch.memory_format:
    """The tensor layout a network runs fastest in on the CPU.

    Channels-last suits the many-channel convolutions of DB-CNN, ResNet and
    DCNN (1.5-2x faster here); VIN's recurrent 2 -> 10 channel convolution
    runs about 8x slower in it, so VIN stays in the default layout.
    """
    return torch.contiguous_format if config.arch == "vin" else torch.channels_last


def resolve_device(name: str) -> torch.device:
    """``auto`` is CUDA when present, else the CPU; otherwise any torch device string."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as error:
        raise ValueError(f"unknown device {name!r} ({error})") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} asked for, but torch sees no CUDA device")
    return device


def parameter_count(network: nn.Module) -> int:
    return sum(p.numel() for p in network.parameters())


def network_from_weights(weights: WeightsFile) -> nn.Module:
    """The network a weights file describes, with its tensors loaded (checked) and in eval mode."""
    network = build_network(weights.config)
    expected = {name: tuple(tensor.shape) for name, tensor in network.state_dict().items()}
    network.load_state_dict(load_state(weights, expected), strict=True)
    return network.eval()
