"""mars-synth-v1: the DEM model, the rendering, the slope rule and the perception baseline."""

from __future__ import annotations

import inspect
import json
import math

import numpy as np
import pytest
from scipy import optimize, stats

import terrain
from terrain import TerrainError, imagery, mars, perceive
from terrain.slope import slope_cost


def fitted_sfd_slope(diameters: np.ndarray, d_min: float, d_max: float) -> float:
    """Maximum-likelihood cumulative slope b of a power law truncated to [d_min, d_max)."""
    logs = np.log(diameters).sum()
    n = len(diameters)

    def negative_log_likelihood(b: float) -> float:
        return -(n * math.log(b) + n * b * math.log(d_min) - (b + 1) * logs - n * math.log(1 - (d_min / d_max) ** b))

    return optimize.minimize_scalar(negative_log_likelihood, bounds=(0.2, 6.0), method="bounded").x


def truncated_power_cdf(d: np.ndarray, b: float, d_min: float, d_max: float) -> np.ndarray:
    return (1 - (d_min / d) ** b) / (1 - (d_min / d_max) ** b)


def central_slope_deg(dem: np.ndarray, mpp: float) -> np.ndarray:
    """Interior-pixel slopes from explicit central differences (independent of np.gradient)."""
    d_row = (dem[2:, 1:-1] - dem[:-2, 1:-1]) / (2 * mpp)
    d_col = (dem[1:-1, 2:] - dem[1:-1, :-2]) / (2 * mpp)
    return np.degrees(np.arctan(np.sqrt(d_row**2 + d_col**2)))


def test_generator_is_deterministic_with_the_documented_layout():
    first = terrain.make("mars-synth-v1", seed=3, size=64)
    again = terrain.make("mars-synth-v1", seed=3, size=64)
    other = terrain.make("mars-synth-v1", seed=4, size=64)
    assert np.array_equal(first.image, again.image) and np.array_equal(first.cost, again.cost)
    assert not np.array_equal(first.image, other.image)
    assert first.image.shape == (2, 64, 64) and first.shape == (16, 16) and first.cell_px == 4
    assert first.meters_per_cell == pytest.approx(2.0)
    gray, edges = first.image
    assert 0 <= gray.min() and gray.max() <= 1
    assert np.allclose(gray * 255, np.rint(gray * 255), atol=1e-4)  # an 8-bit camera product
    assert set(np.unique(edges)) <= {0.0, 1.0} and edges.any()
    assert first.spec["channels"] == ["gray", "edges"] and first.spec["meters_per_pixel"] == 0.5


def test_non_square_scenes_and_the_128_pixel_paper_size():
    world = terrain.make("mars-synth-v1", seed=1, size=(64, 96))
    assert world.image.shape == (2, 64, 96) and world.shape == (16, 24)
    paper = terrain.make("mars-synth-v1", seed=1)
    assert paper.image.shape == (2, 128, 128) and paper.shape == (32, 32)


def test_spec_records_every_parameter_and_round_trips():
    world = terrain.make("mars-synth-v1", seed=9, size=64, max_slope_deg=10.0, sun_elevation_deg=(30.0, 30.0))
    spec = json.loads(json.dumps(world.spec))
    assert spec["params"]["max_slope_deg"] == 10.0 and spec["params"]["meters_per_pixel"] == 0.5
    assert set(spec["params"]) == set(inspect.signature(mars.synthesize).parameters) - {"rng"}
    assert spec["sun"]["elevation_deg"] == 30.0 and 0 <= spec["sun"]["azimuth_deg"] < 360
    rebuilt = terrain.make(spec["generator"], seed=spec["seed"], **spec["params"])
    assert np.array_equal(rebuilt.image, world.image) and np.array_equal(rebuilt.cost, world.cost)
    assert rebuilt.spec == world.spec


@pytest.mark.parametrize("b", [2.0, 2.8])
def test_crater_diameters_follow_the_requested_truncated_power_law(b):
    d_min, d_max = 2.0, 60.0
    diameters = mars.sample_crater_diameters(np.random.default_rng(0), 4000, b, d_min, d_max)
    assert diameters.min() >= d_min and diameters.max() < d_max
    assert fitted_sfd_slope(diameters, d_min, d_max) == pytest.approx(b, abs=0.12)
    assert stats.kstest(diameters, lambda d: truncated_power_cdf(d, b, d_min, d_max)).pvalue > 0.01


def test_generated_crater_populations_match_the_requested_count_and_slope():
    params = {"size": 64, "crater_density": 400.0, "crater_sfd_slope": 2.5, "crater_diameter_m": (2.0, 40.0)}
    scenes = [mars.synthesize(np.random.default_rng(seed), **params) for seed in range(150)]
    counts = np.array([len(s.craters) for s in scenes])
    expected = mars.crater_expected_count(64 * 64 * 0.25e-6, 400.0, 2.5, 2.0, 40.0)
    assert counts.mean() == pytest.approx(expected, abs=4 * math.sqrt(expected / len(scenes)))
    assert counts.var() == pytest.approx(expected, rel=0.35)  # Poisson: variance = mean
    pooled = np.concatenate([s.craters[:, 2] for s in scenes])
    assert fitted_sfd_slope(pooled, 2.0, 40.0) == pytest.approx(2.5, abs=0.1)
    depth_ratio = np.concatenate([s.craters[:, 3] / s.craters[:, 2] for s in scenes])
    assert depth_ratio.min() >= 0.14 and depth_ratio.max() <= 0.2
    degraded = np.concatenate([s.craters[:, 4] > 0 for s in scenes])
    assert degraded.mean() == pytest.approx(0.6, abs=0.05)


def test_fresh_crater_profile_bowl_depth_rim_and_inverse_cube_ejecta():
    mpp, diameter = 0.5, 20.0
    radius_px, depth, rim = diameter / (2 * mpp), 0.17 * diameter, 0.04 * diameter
    dem = np.zeros((129, 129))
    one = np.ones(1)
    mars._stamp_craters(dem, one * 64.5, one * 64.5, one * radius_px, one * depth, one * rim)
    floor, crest = dem.min(), dem.max()
    assert floor == pytest.approx(rim - depth, abs=0.01)
    assert (crest - floor) / diameter == pytest.approx(0.17, abs=0.01)
    assert crest == pytest.approx(rim, rel=0.05)
    # ejecta: height + offset ~ rho^-3 outside the rim, zero beyond 3 radii
    cut = mars.EJECTA_EXTENT**-3
    rho = np.array([1.2, 1.5, 2.0, 2.5])
    heights = np.array([dem[64, 64 + int(round(r * radius_px))] for r in rho])
    sample_rho = (np.array([int(round(r * radius_px)) for r in rho]) + 0.5) / radius_px
    shifted = heights / rim * (1 - cut) + cut
    slope = np.polyfit(np.log(sample_rho), np.log(shifted), 1)[0]
    assert slope == pytest.approx(-3.0, abs=0.05)
    assert dem[64, 64 + int(3.1 * radius_px)] == 0.0


def test_degraded_craters_are_shallower_and_keep_their_volume():
    mpp, diameter = 0.5, 16.0
    radius_px, depth, rim = diameter / (2 * mpp), 0.18 * diameter, 0.04 * diameter
    fresh, degraded = np.zeros((160, 160)), np.zeros((160, 160))
    one = np.ones(1)
    mars._stamp_craters(fresh, one * 80.0, one * 80.0, one * radius_px, one * depth, one * rim)
    mars._add_degraded_crater(degraded, 80.0, 80.0, radius_px, depth, rim, sigma=0.4 * radius_px)
    assert degraded.max() - degraded.min() < 0.7 * (fresh.max() - fresh.min())
    assert degraded.max() < fresh.max()
    assert degraded.sum() == pytest.approx(fresh.sum(), rel=1e-6, abs=1e-6)  # diffusion moves material, keeps it


def test_rocks_cover_the_golombek_area_fraction():
    k = 0.12
    assert mars.golombek_q(k) == pytest.approx(1.79 + 0.152 / k)
    area = 2.0e5
    diameters = mars.sample_rocks(np.random.default_rng(1), area, k, 0.5, 3.0)
    covered = np.sum(np.pi * diameters**2 / 4) / area
    assert covered == pytest.approx(mars.rock_area_fraction(k, 0.5, 3.0), rel=0.05)
    # more abundant rock fields have more rocks of every size
    richer = mars.sample_rocks(np.random.default_rng(1), area, 0.25, 0.5, 3.0)
    assert len(richer) > len(diameters) and np.mean(richer >= 1.5) > np.mean(diameters >= 1.5)


def test_base_surface_has_the_requested_rms_slope_and_slopes_are_central_differences():
    scene = mars.synthesize(np.random.default_rng(2), size=96, crater_density=0.0, rock_abundance=0.0, base_rms_slope_deg=4.0)
    assert len(scene.craters) == 0 and len(scene.rocks) == 0
    assert mars.rms_slope_deg(scene.dem, 0.5) == pytest.approx(4.0, abs=1e-6)
    independent = central_slope_deg(scene.dem, 0.5)
    assert np.sqrt(np.mean(np.tan(np.radians(independent)) ** 2)) == pytest.approx(math.tan(math.radians(4.0)), rel=0.05)


@pytest.mark.parametrize(("limit", "low", "high"), [(10.0, 0.12, 0.5), (25.0, 0.02, 0.2)])
def test_default_scenes_have_plausible_slopes_and_obstacle_fractions(limit, low, high):
    scenes = [mars.synthesize(np.random.default_rng(100 + i), max_slope_deg=limit) for i in range(12)]
    fractions = [np.mean(~np.isfinite(s.cost)) for s in scenes]
    assert low <= np.mean(fractions) <= high
    median_slope = np.median(np.concatenate([central_slope_deg(s.dem, 0.5).ravel() for s in scenes]))
    assert 1.0 <= median_slope <= 8.0
    steepest = max(s.max_slope.max() for s in scenes)
    assert steepest > 30.0  # fresh crater walls and rocks


def test_obstacles_are_exactly_the_cells_steeper_than_the_limit():
    scene = mars.synthesize(np.random.default_rng(5), size=64, max_slope_deg=15.0, slope_cost=3.0)
    px = central_slope_deg(scene.dem, 0.5)
    h, w = scene.cost.shape
    for r in range(1, h - 1):  # interior cells, whose pixels all have central differences
        for c in range(1, w - 1):
            steepest = px[4 * r - 1 : 4 * r + 3, 4 * c - 1 : 4 * c + 3].max()
            if steepest > 15.0 + 1e-9:
                assert np.isinf(scene.cost[r, c])
            else:
                assert scene.cost[r, c] == pytest.approx(1 + 3.0 * (steepest / 15.0) ** 2)


def test_slope_rule_marks_no_data_as_obstacle_and_checks_its_inputs():
    dem = np.zeros((8, 8))
    dem[1, 6] = np.nan
    cost, _ = slope_cost(dem, 1.0, 4, 20.0, 4.0)
    assert np.isinf(cost[0, 1]) and np.isfinite(cost[1, 0]) and cost[1, 0] == 1.0
    with pytest.raises(TerrainError, match="max_slope_deg"):
        slope_cost(dem, 1.0, 4, 95.0, 4.0)
    with pytest.raises(TerrainError, match="split"):
        slope_cost(np.zeros((10, 8)), 1.0, 4, 20.0, 4.0)


def test_hillshade_lights_slopes_facing_the_sun_and_casts_shadows():
    x = np.arange(64) * 0.5
    facing_east = np.tile(-np.tan(np.radians(20)) * x, (64, 1))  # descends eastwards: its normal tilts east
    east_sun = imagery.hillshade(facing_east, 0.5, azimuth_deg=90.0, elevation_deg=40.0, ambient=0.1, shadows=False)
    west_sun = imagery.hillshade(facing_east, 0.5, azimuth_deg=270.0, elevation_deg=40.0, ambient=0.1, shadows=False)
    assert east_sun.mean() > west_sun.mean() + 0.2
    north_facing = np.tile(-np.tan(np.radians(20)) * np.arange(64)[::-1, None] * 0.5, (1, 64))  # rises southwards
    assert (
        imagery.hillshade(north_facing, 0.5, 0.0, 40.0, 0.1, False).mean()
        > imagery.hillshade(north_facing, 0.5, 180.0, 40.0, 0.1, False).mean()
    )
    wall = np.zeros((40, 40))
    wall[:, 20] = 5.0  # a 5 m wall; the sun in the east at 45 degrees: a 10-pixel (5 m) shadow to its west
    lit = imagery.hillshade(wall, 0.5, azimuth_deg=90.0, elevation_deg=45.0, ambient=0.0) > 0
    assert not lit[20, 11:20].any() and lit[20, 5:9].all() and lit[20, 21:].all()


def test_scenes_read_as_craters_not_noise():
    """Crater floors in shadow or light: the image varies with the DEM, not with the noise."""
    scene = mars.synthesize(np.random.default_rng(8), sensor_noise=0.0)
    noisy = mars.synthesize(np.random.default_rng(8))
    assert np.std(noisy.gray - scene.gray) < 0.02  # the noise is small ...
    assert np.std(scene.gray) > 3 * np.std(noisy.gray - scene.gray)  # ... next to the shading signal
    edge_cells = scene.edges.reshape(32, 4, 32, 4).max(axis=(1, 3)) > 0
    steep = scene.max_slope > 20.0
    assert edge_cells[steep].mean() > 2 * edge_cells[~steep].mean()  # edges trace steep ground


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"size": 50}, "split"),
        ({"cell_px": 0}, "cell_px"),
        ({"meters_per_pixel": -1.0}, "meters_per_pixel"),
        ({"crater_diameter_m": (5.0, 5.0)}, "low < high"),
        ({"depth_ratio": (0.3, 0.1)}, "depth_ratio"),
        ({"hurst": 1.5}, "hurst"),
        ({"rock_abundance": 1.0}, "rock_abundance"),
        ({"max_slope_deg": 0.0}, "max_slope_deg"),
        ({"sun_elevation_deg": (0.0, 10.0)}, "sun_elevation_deg"),
    ],
)
def test_bad_mars_parameters_name_the_problem(params, message):
    with pytest.raises(TerrainError, match=message):
        terrain.make("mars-synth-v1", seed=0, **params)


def test_perceive_recovers_most_obstacles_from_the_image_alone():
    worlds = [terrain.make("mars-synth-v1", seed=500 + i, max_slope_deg=10.0) for i in range(12)]
    scores = [terrain.obstacle_recovery(w, perceive(w, max_slope_deg=10.0)) for w in worlds]
    base_rate = np.mean([np.mean(~w.free) for w in worlds])
    assert np.mean([s["f1"] for s in scores]) > 0.65
    assert np.mean([s["precision"] for s in scores]) > 2 * base_rate
    estimate = perceive(worlds[0], max_slope_deg=10.0)
    assert np.array_equal(estimate.image, worlds[0].image)  # it used the image ...
    assert estimate.spec["perceived"]["method"] == "shading-gradient"
    blind = perceive(np.asarray(worlds[0].image), cell_px=4, max_slope_deg=10.0)
    assert np.array_equal(blind.cost, estimate.cost)  # ... and nothing else


def test_perceive_reads_binary_images_as_occupancy_and_checks_inputs():
    grid = terrain.make("grid-rects-v1", seed=3, size=24)
    assert terrain.obstacle_recovery(grid, perceive(grid)) == {
        "precision": 1.0,
        "recall": 1.0,
        "f1": 1.0,
        "iou": 1.0,
        "true_obstacles": int((~grid.free).sum()),
        "flagged": int((~grid.free).sum()),
    }
    with pytest.raises(TerrainError, match="cell_px"):
        perceive(np.zeros((2, 8, 8)))
    with pytest.raises(TerrainError, match="split"):
        perceive(np.zeros((2, 10, 8)), cell_px=4)
    for cell_px in (0, -4, 2.0, True):
        with pytest.raises(TerrainError, match="cell_px must be a positive integer"):
            perceive(np.zeros((8, 8)), cell_px=cell_px)
        with pytest.raises(TerrainError, match="cell_px must be a positive integer"):
            perceive(grid, cell_px=cell_px)
    with pytest.raises(TerrainError, match="gain must be a positive number"):
        perceive(grid, gain="2")


def test_obstacle_recovery_counts_by_hand():
    truth = np.array([[np.inf, np.inf, 1.0], [1.0, 1.0, 1.0]])
    guess = np.array([[np.inf, 1.0, np.inf], [1.0, 1.0, 1.0]])
    scores = terrain.obstacle_recovery(truth, guess)
    assert scores["precision"] == 0.5 and scores["recall"] == 0.5 and scores["iou"] == pytest.approx(1 / 3)
    with pytest.raises(TerrainError, match="compare"):
        terrain.obstacle_recovery(truth, guess[:1])
