"""The networks: shapes on any map, Q everywhere from one pass, receptive fields, parameter counts from Table 3.1."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learned.inputs import COORD_SCALE, batch_inputs, input_channels
from learned.models import MODELS, NetworkConfig, model_config
from learned.networks import LayoutAverage, bellman_init, build_network, network_from_weights, parameter_count, pool_strides
from learned.training import start_from
from learned.weights import WeightsError, find
from terrain.moves import ACTION_DELTAS, ACTION_LENGTHS

SIZES = [(16, 16), (9, 23), (14, 11), (1, 12), (5, 31)]


def _q(network: torch.nn.Module, x: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return network.eval()(torch.from_numpy(x)).numpy()


@pytest.mark.parametrize("model", sorted(MODELS))
def test_q_shape_on_square_and_non_square_grid_maps(model):
    torch.manual_seed(0)
    network = build_network(model_config(model, image_channels=1, cell_px=1, vin_iterations=5))
    for h, w in SIZES:
        images = np.zeros((2, 1, h, w), dtype=np.float32)
        x = batch_inputs(images, np.array([[0, 0], [h - 1, w - 1]]), 1, network_coords(model))
        q = _q(network, x)
        assert q.shape == (2, 8, h, w)
        assert np.isfinite(q).all()


@pytest.mark.parametrize("model", sorted(MODELS))
def test_q_shape_on_mars_like_images(model):
    """Two image channels at cell_px = 4: Q comes out at planning-cell resolution."""
    network = build_network(model_config(model, image_channels=2, cell_px=4, vin_iterations=5))
    for h, w in [(8, 8), (6, 10), (2, 3)]:
        x = batch_inputs(np.random.default_rng(0).random((1, 2, 4 * h, 4 * w)), np.array([[1, 1]]), 4, network_coords(model))
        assert _q(network, x).shape == (1, 8, h, w)


def network_coords(model: str) -> bool:
    return MODELS[model].coords


def test_pool_strides_shrink_exactly_to_the_grid():
    assert pool_strides(1) == (1, 1, 1)
    assert pool_strides(2) == (2, 1, 1)
    assert pool_strides(4) == (2, 2, 1)
    assert pool_strides(8) == (2, 2, 2)
    assert pool_strides(3) == (1, 1, 3)


def test_dbcnn_fuses_branches_as_fc3_over_the_concatenation():
    """The split evaluation of Fc-3 equals Fc-3 applied to [f1, f2(cell)] at every cell."""
    torch.manual_seed(3)
    network = build_network(NetworkConfig("dbcnn")).eval()
    x = torch.from_numpy(
        batch_inputs(np.random.default_rng(1).random((2, 1, 12, 17)) > 0.8, np.array([[3, 4], [0, 16]]), 1, False)
    )
    with torch.inference_mode():
        features = network.reprocessing(x)
        f1, f2 = network.branch_one(features), network.branch_two(features)
        joined = torch.cat([f1[:, :, None, None].expand(-1, -1, 12, 17), f2], dim=1)
        expected = network.fc3(joined)
        assert torch.allclose(network(x), expected, atol=1e-6)


def _q_change(network, image: np.ndarray, goal_a, goal_b, coords: bool) -> np.ndarray:
    """|Q(goal_a) - Q(goal_b)| summed over actions, per cell."""
    qa = _q(network, batch_inputs(image[None], np.array([goal_a]), 1, coords))[0]
    qb = _q(network, batch_inputs(image[None], np.array([goal_b]), 1, coords))[0]
    return np.abs(qa - qb).sum(axis=0)


def test_branch_one_is_global_and_resnet_is_local():
    """Moving the goal far away changes DB-CNN's Q at every cell (through f1) but not ResNet's far from both goals."""
    torch.manual_seed(0)
    image = np.zeros((1, 48, 48), dtype=np.float32)
    dbcnn = build_network(NetworkConfig("dbcnn"))
    resnet = build_network(NetworkConfig("resnet"))
    torch.manual_seed(0)
    with torch.no_grad():  # make sure f1 is not dead at this initialisation
        dbcnn.branch_one.fc2.bias.fill_(0.5)
    far_goal_a, far_goal_b = (2, 2), (2, 45)
    corner = (slice(36, 48), slice(20, 28))  # more than 30 cells from both goals
    assert (_q_change(dbcnn, image, far_goal_a, far_goal_b, False)[corner] > 0).all()
    assert np.allclose(_q_change(resnet, image, far_goal_a, far_goal_b, False)[corner], 0.0)


def test_vin_sees_about_k_cells():
    """A VIN with K iterations does not see a goal farther than about K cells (each iteration moves value one cell)."""
    torch.manual_seed(0)
    vin = build_network(NetworkConfig("vin", vin_iterations=6))
    image = np.zeros((1, 10, 40), dtype=np.float32)
    change = _q_change(vin, image, (5, 0), (5, 1), False)
    assert change[:, 20:].max() == 0.0  # 19+ cells away: untouched
    assert change[:, :5].max() > 0.0


def test_vin_forward_and_gradients_match_the_textbook_recurrence():
    """The hoisted reward half and the im2col convolutions compute the same Q and the same weight gradients."""
    torch.manual_seed(3)
    vin = build_network(NetworkConfig("vin", vin_iterations=12))
    x = torch.from_numpy(batch_inputs(np.random.default_rng(0).random((2, 1, 13, 17)), np.array([[3, 4], [10, 2]]), 1, False))
    fast, reference = vin.forward_for_training(x), vin.forward_by_definition(x)
    torch.testing.assert_close(fast, reference, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(vin(x), fast)  # with gradients, the training path runs
    fast_grad = torch.autograd.grad(fast.square().sum(), vin.q.weight)[0]
    reference_grad = torch.autograd.grad(vin.forward_by_definition(x).square().sum(), vin.q.weight)[0]
    torch.testing.assert_close(fast_grad, reference_grad, rtol=1e-4, atol=1e-5)


def test_bellman_init_makes_each_iteration_a_bellman_backup():
    """q_a(s) = len_a * r(s + d_a) + v(s + d_a) (0 off the map), v = max_a q_a, and Q_a = q_a."""
    torch.manual_seed(0)
    vin = build_network(NetworkConfig("vin", vin_iterations=3))
    bellman_init(vin, noise=0.0)
    rng = np.random.default_rng(1)
    r, v = rng.normal(size=(5, 7)), rng.normal(size=(5, 7))
    with torch.no_grad():
        q = vin.q(torch.tensor(np.stack([r, v])[None], dtype=torch.float32))[0].numpy()
    padded_r, padded_v = np.pad(r, 1), np.pad(v, 1)
    for action, ((d_row, d_col), length) in enumerate(zip(ACTION_DELTAS, ACTION_LENGTHS)):
        neighbour = np.s_[1 + d_row : 6 + d_row, 1 + d_col : 8 + d_col]
        np.testing.assert_allclose(q[action], length * padded_r[neighbour] + padded_v[neighbour], rtol=1e-6, atol=1e-6)
    assert np.all(q[8:].max(axis=0) <= q[:8].max(axis=0) + 1e-6)  # the spare channels never win over a move
    np.testing.assert_array_equal(vin.policy.weight[:, :8, 0, 0].detach().numpy(), np.eye(8))


def test_coordinate_channels_are_goal_relative():
    x = batch_inputs(np.zeros((1, 1, 8, 12)), np.array([[2, 7]]), 1, True)[0]
    assert x.shape[0] == input_channels(1, True) == 5
    assert x[1, 2, 7] == 1.0 and x[1].sum() == 1.0  # goal channel
    assert x[2, 0, 3] == pytest.approx(2 / COORD_SCALE) and x[3, 0, 3] == pytest.approx(4 / COORD_SCALE)
    assert x[4, 2, 7] == 0.0 and x[4, 5, 3] == pytest.approx(5 / COORD_SCALE)  # 3-4-5 triangle
    pixels = batch_inputs(np.zeros((1, 2, 8, 8)), np.array([[1, 0]]), 4, True)[0]
    assert pixels[2].sum() == 16.0 and pixels[2, 4:8, 0:4].all()  # the goal cell's 4x4 pixels


def test_parameter_counts_follow_table_3_1():
    """Counted by hand from the layer list (kernels x in-channels + bias, per output channel)."""

    def conv(cin, cout, k):
        return cout * (cin * k * k + 1)

    c_in = 2  # obstacle map + goal
    reprocessing = conv(c_in, 6, 5) + conv(6, 12, 4)
    branch_two = conv(12, 20, 5) + 4 * conv(20, 20, 3) + conv(20, 10, 3)
    branch_one = conv(12, 20, 5) + 3 * conv(20, 20, 3) + (20 * 192 + 192) + (192 * 10 + 10)
    assert parameter_count(build_network(NetworkConfig("dbcnn"))) == reprocessing + branch_one + branch_two + 8 * 21
    assert parameter_count(build_network(NetworkConfig("resnet"))) == reprocessing + branch_two + 8 * 11
    assert parameter_count(build_network(NetworkConfig("dcnn"))) == reprocessing + branch_two + 8 * 11
    context = conv(12, 32, 3) + 8 * conv(32, 32, 3) + conv(32, 20, 1)
    coord_ctx = conv(c_in + 3, 6, 5) - conv(c_in, 6, 5) + parameter_count(build_network(NetworkConfig("dbcnn"))) + context
    assert parameter_count(build_network(NetworkConfig("dbcnn-ctx", coords=True))) == coord_ctx
    flat_fc1 = (20 * 4 * 4 * 192 + 192) - (20 * 192 + 192)  # Fc-1 reads a 4x4 layout of branch one's 20 channels
    assert parameter_count(build_network(NetworkConfig("dbcnn-flat"))) == parameter_count(build_network(NetworkConfig("dbcnn"))) + flat_fc1
    vin = conv(c_in, 150, 3) + 150 + 10 * 2 * 9 + 10 * 8
    assert parameter_count(build_network(NetworkConfig("vin"))) == vin


def test_global_average_cannot_tell_where_the_goal_is_and_the_flattened_layout_can():
    """On an empty map, moving the goal far from every border leaves dbcnn's f1 unchanged (its Fc-1 reads the
    global average of translation-equivariant features); dbcnn-flat's Fc-1 reads a 4x4 layout and sees the move."""
    # Branch one's features reach about 27 px: each goal at least 54 px from every border, and the two 48 px
    # apart, a multiple of branch one's total stride of 4, so the global average sees the same features moved.
    empty = np.zeros((2, 1, 160, 160), dtype=np.float32)
    x = torch.from_numpy(batch_inputs(empty, np.array([[56, 56], [104, 104]]), 1, False))
    for arch, moves in (("dbcnn", False), ("dbcnn-flat", True)):
        torch.manual_seed(1)
        network = build_network(NetworkConfig(arch)).eval()
        with torch.no_grad():
            network.branch_one.fc2.bias.fill_(0.5)  # f1 alive at this initialisation
            f1 = network.branch_one(network.reprocessing(x))
        assert f1[0].abs().sum() > 0
        assert torch.allclose(f1[0], f1[1], rtol=0, atol=1e-6) != moves, arch


@pytest.mark.parametrize("shape", [(16, 16), (8, 8), (5, 7), (1, 3), (3, 1), (9, 23), (4, 4)])
def test_layout_average_is_adaptive_average_pooling(shape):
    """The device-portable layout average gives the bins of F.adaptive_avg_pool2d, on sizes that do not divide."""
    x = torch.randn(2, 3, *shape, generator=torch.Generator().manual_seed(0))
    for side in (1, 4):
        expected = torch.nn.functional.adaptive_avg_pool2d(x, side).flatten(1)
        assert torch.allclose(LayoutAverage(side)(x), expected, rtol=0, atol=1e-6)


def test_context_branch_lets_an_obstacle_far_away_change_q_cell_by_cell():
    """dbcnn-coord sees a far obstacle only through f1 (one offset per map and action, the same at every
    cell); dbcnn-coord-ctx's coarse branch makes the change differ from cell to cell."""
    torch.manual_seed(0)
    empty = np.zeros((1, 64, 64), dtype=np.float32)
    wall = empty.copy()
    wall[0, 28:32, 30:62] = 1.0  # 20+ cells below the observed corner: beyond branch two's 11
    corner = (slice(0, 8), slice(0, 8))
    for model, varies in (("dbcnn-coord", False), ("dbcnn-coord-ctx", True)):
        network = build_network(model_config(model, image_channels=1, cell_px=1))
        with torch.no_grad():
            network.branch_one.fc2.bias.fill_(0.5)  # f1 alive at this initialisation
            if network.context is not None:
                torch.nn.init.normal_(network.context.out.weight, std=0.1)  # trained, the context is not zero
        qa = _q(network, batch_inputs(empty[None], np.array([[4, 4]]), 1, True))[0]
        qb = _q(network, batch_inputs(wall[None], np.array([[4, 4]]), 1, True))[0]
        change = (qb - qa)[:, corner[0], corner[1]]
        spread = change.max(axis=(1, 2)) - change.min(axis=(1, 2))  # per action, over the corner's cells
        assert (spread > 1e-6).any() == varies, model


def test_dbcnn_coord_weights_start_a_ctx_network_that_plans_the_same():
    """The context branch's output layer starts at zero, so loading dbcnn-coord weights reproduces its Q exactly."""
    torch.manual_seed(1)
    ctx = build_network(model_config("dbcnn-coord-ctx", image_channels=1, cell_px=1)).eval()
    record = start_from(ctx, "dbcnn-coord-grid64")
    assert record["model"] == "dbcnn-coord" and record["tensors"] == len(find("dbcnn-coord-grid64").sidecar["tensors"])
    reference = network_from_weights(find("dbcnn-coord-grid64"))
    image = (np.random.default_rng(2).random((2, 1, 40, 52)) > 0.8).astype(np.float32)
    x = batch_inputs(image, np.array([[3, 4], [30, 50]]), 1, True)
    assert np.array_equal(_q(ctx, x), _q(reference, x))


def test_weights_of_another_architecture_do_not_start_a_run():
    with pytest.raises(WeightsError, match="reprocessing.0.0.weight is"):  # dbcnn-coord has 5 input channels, dbcnn 2
        start_from(build_network(model_config("dbcnn", image_channels=1, cell_px=1)), "dbcnn-coord-grid64")
    with pytest.raises(WeightsError, match="no counterpart"):
        start_from(build_network(model_config("resnet", image_channels=1, cell_px=1)), "dbcnn-grid64")
