"""Inference API hardening: what ``PrediFlow.predict`` and ``StreamingPredictor`` accept/refuse.

A tiny untrained (but perturbed, so not trivially zero) SwiftDiff + FlowRefiner pipeline with
T_o = 4, T_p = 6, J = 2 human joints and K = 2 robot keypoints; every call takes milliseconds.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prediflow.models.predictors import SwiftDiff
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.models.refiners import FlowRefiner
from prediflow.pipeline import Deployment, PrediFlow, StreamingPredictor

T_O, T_P, J, K, L = 4, 6, 2, 2, 5


def _build(robot: bool, refiner: bool = True) -> PrediFlow:
    torch.manual_seed(0)
    pred = SwiftDiff(T_O, T_P, J, L, latent=16, depth=1, dropout=0.0)
    with torch.no_grad():  # the zero-initialised head would make every output trivial
        for p in pred.parameters():
            p.add_(0.05 * torch.randn(p.shape))
    ref = None
    if refiner:
        ref = FlowRefiner(
            L, 3 * J, 3 * K if robot else None, latent=16, depth=1, n_heads=2, ff_dim=16
        )
        ref.set_alpha(1.0)
    return PrediFlow(FrozenPredictor(pred), ref, T_O, T_P, L, robot_cond=robot).eval()


@pytest.fixture(scope="module")
def model() -> PrediFlow:
    """Robot-conditioned pipeline (needs_robot is True)."""
    return _build(robot=True)


@pytest.fixture(scope="module")
def plain() -> PrediFlow:
    """Pipeline without robot conditioning."""
    return _build(robot=False)


def obs(b: int = 2, t: int = T_O, p: int = J, seed: int = 0) -> torch.Tensor:
    """(B, T, P, 3) random poses, metres."""
    return torch.randn(b, t, p, 3, generator=torch.Generator().manual_seed(seed))


def gen() -> torch.Generator:
    return torch.Generator().manual_seed(7)


# ------------------------------------------------------------------------- input types
@pytest.mark.parametrize(
    "convert",
    [
        lambda x: x.numpy(),
        lambda x: x.numpy().astype(np.float16),
        lambda x: x.double(),
        lambda x: x.double().numpy(),
        lambda x: x.half(),
        lambda x: (x * 100).round().to(torch.int64),
        lambda x: (x * 100).round().to(torch.int32).numpy(),
        lambda x: x.numpy()[:, ::-1].copy()[:, ::-1],  # negative strides
    ],
    ids=["np32", "np16", "t64", "np64", "t16", "tint64", "npint32", "npstrided"],
)
def test_numpy_and_any_real_dtype_are_converted_to_the_model_dtype(model, convert) -> None:
    human, robot = obs(), obs(p=K, seed=1)
    out = model.predict(convert(human), convert(robot), n=3, m=2)
    assert out.shape == (2, 3, T_P, J, 3)
    assert out.dtype == torch.float32 and torch.isfinite(out).all()
    ref = model.predict(
        torch.from_numpy(np.ascontiguousarray(convert(human), dtype=np.float32)),
        torch.from_numpy(np.ascontiguousarray(convert(robot), dtype=np.float32)),
        n=3,
        m=2,
        generator=gen(),
    )
    again = model.predict(convert(human), convert(robot), n=3, m=2, generator=gen())
    assert torch.equal(again, ref)
    y_init, y = model.sample_dct(convert(human), convert(robot), n=2, m=2)
    assert y_init.shape == (2, 2, L, 3 * J) and y.dtype == torch.float32
    assert model.condition(convert(human)).shape == (2, L, 3 * J)


@pytest.mark.parametrize("which", ["human", "robot"])
@pytest.mark.parametrize(
    "bad",
    [
        lambda x: x.tolist(),
        lambda x: "poses",
        lambda x: x.to(torch.complex64),
        lambda x: x.numpy().astype(np.complex128),
        lambda x: x > 0,
        lambda x: x.numpy().astype(object),
        lambda x: 3.0,
    ],
    ids=["list", "str", "tcomplex", "npcomplex", "bool", "npobject", "float"],
)
def test_non_arrays_are_type_errors_naming_the_argument(model, which, bad) -> None:
    human, robot = obs(), obs(p=K, seed=1)
    args = {"human": human, "robot": robot}
    args[which] = bad(args[which])
    with pytest.raises(TypeError, match=which):
        model.predict(args["human"], args["robot"], n=2, m=2)
    with pytest.raises(TypeError, match=which):
        model.sample_dct(args["human"], args["robot"], n=2, m=2)


# ------------------------------------------------------------------------- value errors
def test_empty_batch_is_refused(model) -> None:
    with pytest.raises(ValueError, match=r"human is an empty batch \(B = 0\)"):
        model.predict(obs(b=0), obs(b=0, p=K), n=2, m=2)
    with pytest.raises(ValueError, match="empty batch"):
        model.predict(obs(b=0).numpy(), obs(b=0, p=K).numpy(), n=2, m=2)


def test_zero_joints_are_refused(model) -> None:
    with pytest.raises(ValueError, match="human has zero joints"):
        model.predict(obs(p=0), obs(p=K), n=2, m=2)
    with pytest.raises(ValueError, match="robot has zero joints/keypoints"):
        model.predict(obs(), obs(p=0), n=2, m=2)


def test_wrong_joint_count_is_refused(model) -> None:
    with pytest.raises(ValueError, match="human has 3 joints, the model expects 2"):
        model.predict(obs(p=3), obs(p=K), n=2, m=2)
    with pytest.raises(ValueError, match="robot has 5 keypoints, the model expects 2"):
        model.predict(obs(), obs(p=5), n=2, m=2)


@pytest.mark.parametrize("name", ["n", "m"])
@pytest.mark.parametrize("value", [2.5, 3.0, True, False, "3", 0, -1, np.float64(2.0)])
def test_bad_counts_are_value_errors(model, name, value) -> None:
    kwargs = {"n": 2, "m": 2, name: value}
    with pytest.raises(ValueError, match=f"{name} must be an integer >= 1"):
        model.predict(obs(), obs(p=K), **kwargs)
    with pytest.raises(ValueError, match=f"{name} must be an integer >= 1"):
        model.sample_dct(obs(), obs(p=K), **kwargs)
    with pytest.raises(ValueError, match=f"{name} must be an integer >= 1"):
        StreamingPredictor(model, **kwargs)


def test_none_counts_take_the_models_deploy_defaults(model) -> None:
    # predict() and StreamingPredictor read None as "the model file's deploy.n / deploy.m / agg"
    # (50, 10, mean unless its preset chose others); sample_dct has no defaults.
    model.deploy = Deployment(3, 2, "all")
    try:
        assert model.predict(obs(), obs(p=K), n=None, m=None, agg=None).shape[1] == 6
        assert model.predict(obs(), obs(p=K), m=None, agg="mean").shape[1] == 3
        stream = StreamingPredictor(model, n=None)
        assert (stream.n, stream.m, stream.agg) == (3, 2, "all")
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            model.sample_dct(obs(), obs(p=K), n=None, m=2)
    finally:
        model.deploy = Deployment()


def test_numpy_integer_counts_are_accepted(model) -> None:
    out = model.predict(obs(), obs(p=K), n=np.int64(3), m=np.int32(2), agg="all")
    assert out.shape == (2, 6, T_P, J, 3)


@pytest.mark.parametrize("agg", ["median", "MEAN", "", 1])
def test_unknown_agg_is_refused_with_or_without_refiner(model, agg) -> None:
    with pytest.raises(ValueError, match='agg must be "mean" or "all"'):
        model.predict(obs(), obs(p=K), n=2, m=2, agg=agg)
    bare = _build(robot=False, refiner=False)
    with pytest.raises(ValueError, match='agg must be "mean" or "all"'):
        bare.predict(obs(), n=2, m=2, agg=agg)
    with pytest.raises(ValueError, match='agg must be "mean" or "all"'):
        StreamingPredictor(model, agg=agg)


@pytest.mark.parametrize(
    ("robot", "message"),
    [
        (obs(b=3, p=K), "robot has batch size 3 but human has 2"),
        (obs(t=T_O + 1, p=K), "robot has 5 frames but human has 4"),
        (obs(p=K)[..., :2], r"robot must be \(B, T, K, 3\)"),
        (obs(p=K)[0], r"robot must be \(B, T, K, 3\)"),
    ],
    ids=["batch", "frames", "lastdim", "rank"],
)
def test_robot_must_match_human(model, robot, message) -> None:
    with pytest.raises(ValueError, match=message):
        model.predict(obs(), robot, n=2, m=2)
    with pytest.raises(ValueError, match=message):
        model.sample_dct(obs(), robot, n=2, m=2)


def test_unbatched_human_needs_unbatched_robot(model) -> None:
    with pytest.raises(ValueError, match="human is unbatched"):
        model.predict(obs()[0], obs(p=K), n=2, m=2)
    assert model.predict(obs()[0], obs(p=K)[0], n=2, m=2).shape == (2, T_P, J, 3)


@pytest.mark.parametrize("scale", [1e30, 1e36])
def test_huge_finite_input_is_an_out_of_range_error_not_nan(model, scale) -> None:
    with pytest.raises(ValueError, match=r"not finite.*out of range.*metres"):
        model.predict(obs() * scale, obs(p=K), n=2, m=2)


def test_input_beyond_float32_is_an_out_of_range_error(model) -> None:
    with pytest.raises(ValueError, match=r"human has values beyond the range of torch.float32"):
        model.predict(obs().double() * 1e300, obs(p=K), n=2, m=2)


def test_existing_errors_are_kept(model) -> None:
    bad = obs()
    bad[0, 1, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="human contains NaN or inf"):
        model.predict(bad, obs(p=K), n=2, m=2)
    with pytest.raises(ValueError, match="robot contains NaN or inf"):
        model.predict(obs(), bad[:, :, :K].numpy() * np.inf, n=2, m=2)
    with pytest.raises(ValueError, match="observation has 3 frames, need T_o=4"):
        model.condition(obs(t=3))
    with pytest.raises(ValueError, match="human has 3 frames, need T_o=4"):
        model.predict(obs(t=3), obs(t=3, p=K), n=2, m=2)
    with pytest.raises(ValueError, match="no robot observation was given"):
        model.predict(obs(), None, n=2, m=2)


# ------------------------------------------------------------------------------ history
def test_a_long_history_uses_its_most_recent_frames(model) -> None:
    human, robot = obs(t=T_O + 5), obs(t=T_O + 5, p=K, seed=1)
    assert torch.equal(model.condition(human), model.condition(human[:, -T_O:]))
    a = model.predict(human, robot, n=3, m=2, generator=gen())
    b = model.predict(human[:, -T_O:], robot[:, -T_O:], n=3, m=2, generator=gen())
    c = model.predict(human[:, :T_O], robot[:, :T_O], n=3, m=2, generator=gen())
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


# ---------------------------------------------------------------------------- streaming
def _frames(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, J, 3)), rng.standard_normal((n, K, 3))


def test_stream_accepts_numpy_and_matches_predict_on_the_aligned_window(model) -> None:
    hum, rob = _frames(T_O + 2)
    stream = StreamingPredictor(model, n=3, m=2)
    outs = []
    for t in range(T_O + 2):
        torch.manual_seed(t)
        outs.append(stream.push(hum[t], rob[t]))
    assert all(o is None for o in outs[: T_O - 1])
    assert stream.ready and outs[-1].shape == (3, T_P, J, 3)
    torch.manual_seed(T_O + 1)
    want = model.predict(hum[-T_O:], rob[-T_O:], n=3, m=2)
    assert torch.equal(outs[-1], want)


def test_stream_gap_resets_both_buffers_and_refills_aligned(model) -> None:
    hum, rob = _frames(3 * T_O)
    stream = StreamingPredictor(model, n=2, m=2)
    for t in range(T_O):
        last = stream.push(hum[t], rob[t])
    assert last is not None
    assert stream.push(hum[T_O], None) is None  # a robot frame is missing: gap
    assert stream.n_gaps == 1 and not stream.ready
    outs = []
    for t in range(T_O + 1, 2 * T_O + 1):
        torch.manual_seed(t)
        outs.append(stream.push(hum[t], rob[t]))
    assert all(o is None for o in outs[:-1]) and outs[-1] is not None
    torch.manual_seed(2 * T_O)
    want = model.predict(hum[T_O + 1 : 2 * T_O + 1], rob[T_O + 1 : 2 * T_O + 1], n=2, m=2)
    assert torch.equal(outs[-1], want)  # human and robot frames are the same instants


def test_stream_reset(model) -> None:
    hum, rob = _frames(2 * T_O)
    stream = StreamingPredictor(model, n=2, m=2)
    for t in range(T_O):
        stream.push(hum[t], rob[t])
    assert stream.ready
    stream.reset()
    assert not stream.ready
    outs = [stream.push(hum[t], rob[t]) for t in range(T_O, 2 * T_O)]
    assert all(o is None for o in outs[:-1]) and outs[-1].shape == (2, T_P, J, 3)


def test_stream_invalid_frame_raises_and_leaves_buffers_untouched(model) -> None:
    hum, rob = _frames(T_O)
    stream = StreamingPredictor(model, n=2, m=2)
    for t in range(T_O - 1):
        stream.push(hum[t], rob[t])
    with pytest.raises(ValueError, match="human contains NaN or inf"):
        stream.push(np.full((J, 3), np.nan), rob[0])
    with pytest.raises(ValueError, match="robot frame of shape"):
        stream.push(hum[0], np.zeros((K + 1, 3)))
    with pytest.raises(ValueError, match=r"a human frame must be \(P, 3\)"):
        stream.push(hum[:1], rob[0])
    with pytest.raises(TypeError, match="robot"):
        stream.push(hum[0], rob[0].tolist())
    assert not stream.ready
    assert stream.push(hum[-1], rob[-1]).shape == (2, T_P, J, 3)


def test_stream_without_robot_conditioning_ignores_the_robot(plain) -> None:
    hum, rob = _frames(T_O)
    stream = StreamingPredictor(plain, n=2, m=2)
    outs = [stream.push(hum[t], rob[t] if t % 2 else None) for t in range(T_O)]
    assert all(o is None for o in outs[:-1]) and outs[-1].shape == (2, T_P, J, 3)
    assert stream.n_gaps == 0


# ----------------------------------------------------------------------------- property
# A valid call is drawn, then zero, one or two faults are injected, so that both the success
# path (any real dtype, container, batch size, history length, count) and every error path
# are exercised.
REAL_DTYPES = [np.float16, np.float32, np.float64, np.int32, np.int64, np.uint8]
FAULTS = [
    "empty_batch",
    "few_frames",
    "joints",
    "last_dim",
    "bool",
    "complex",
    "list",
    "nan",
    "inf",
    "huge",
    "robot_missing",
    "robot_shape",
    "robot_frames",
    "robot_batch",
    "robot_list",
    "n",
    "m",
    "agg",
]


def _array(
    rng: np.random.Generator, shape: tuple[int, ...], dtype: type, scale: float
) -> np.ndarray:
    """Random ``shape`` array of ``dtype`` (casts wrap or saturate silently) of size ``scale``."""
    x = rng.standard_normal(shape) * scale
    with np.errstate(all="ignore"):
        return x.astype(dtype)


@settings(
    max_examples=200,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    seed=st.integers(0, 2**16),
    b=st.sampled_from([None, 1, 2, 3]),
    t=st.integers(T_O, T_O + 3),
    dtype=st.sampled_from(REAL_DTYPES),
    scale=st.sampled_from([0.0, 1e-3, 1.0, 10.0]),
    as_torch=st.booleans(),
    n=st.sampled_from([1, 2, 3, np.int64(2)]),
    m=st.sampled_from([1, 2, np.int32(2)]),
    agg=st.sampled_from(["mean", "all"]),
    robot_model=st.booleans(),
    faults=st.sets(st.sampled_from(FAULTS), max_size=2),
    huge=st.sampled_from([1e20, 1e30, 1e36, 1e300]),
    bad_count=st.sampled_from([0, -1, 2.5, 2.0, True, "3", None]),
)
def test_predict_fuzz_returns_finite_documented_shape_or_clear_error(
    model,
    plain,
    seed,
    b,
    t,
    dtype,
    scale,
    as_torch,
    n,
    m,
    agg,
    robot_model,
    faults,
    huge,
    bad_count,
) -> None:
    """Every call returns a finite (B, S, T_p, J, 3) tensor or raises ValueError/TypeError."""
    rng = np.random.default_rng(seed)
    lead = (0,) if "empty_batch" in faults else () if b is None else (b,)
    frames = T_O - 1 if "few_frames" in faults else t
    joints = int(rng.choice([0, 1, 3])) if "joints" in faults else J
    human = _array(rng, (*lead, frames, joints, 2 if "last_dim" in faults else 3), np.float64, 1)
    human = human * (huge if "huge" in faults else scale)
    if human.size and ("nan" in faults or "inf" in faults):
        human.flat[rng.integers(human.size)] = np.nan if "nan" in faults else -np.inf
    cast = np.bool_ if "bool" in faults else np.complex64 if "complex" in faults else dtype
    with np.errstate(all="ignore"):
        human = human.astype(cast)
    r_lead = (lead[0] + 1,) if "robot_batch" in faults and lead else lead
    r_frames = frames + 1 if "robot_frames" in faults else frames
    robot = _array(rng, (*r_lead, r_frames, K, 2 if "robot_shape" in faults else 3), dtype, 1)
    if as_torch:
        human, robot = torch.from_numpy(human), torch.from_numpy(robot)
    if "list" in faults:
        human = human.tolist()
    robot = None if "robot_missing" in faults else [[0.0]] if "robot_list" in faults else robot
    n = bad_count if "n" in faults else n
    m = bad_count if "m" in faults else m
    agg = "median" if "agg" in faults else agg
    net = model if robot_model else plain
    try:
        out = net.predict(human, robot, n=n, m=m, agg=agg)
    except (ValueError, TypeError) as err:
        assert str(err)
        return
    n, m, agg = net.deploy.resolve(n, m, agg)  # None: the model's deployment default
    s = int(n) * (int(m) if agg == "all" else 1)
    want = (s, T_P, J, 3) if not lead else (lead[0], s, T_P, J, 3)
    assert isinstance(out, torch.Tensor) and tuple(out.shape) == want
    assert out.dtype == torch.float32 and torch.isfinite(out).all()


# ------------------------------------------------------------------------- one DCT matrix
def test_the_pipeline_uses_the_predictors_dct_matrix_and_checks_its_window(model) -> None:
    """One (L, T) DCT matrix per model: the predictor's, which the pipeline reads, not copies."""
    inner = model.predictor.predictor
    assert model.dct is inner.dct
    assert model.dct.shape == (L, T_O + T_P)
    pred = SwiftDiff(T_O, T_P, J, L, latent=16, depth=1, dropout=0.0)
    with pytest.raises(ValueError, match=r"predictor is built for .* \(4, 6, 5\), the pipeline"):
        PrediFlow(FrozenPredictor(pred), None, T_O, T_P, L + 1)
    with pytest.raises(ValueError, match=r"predictor is built for"):
        PrediFlow(FrozenPredictor(pred), None, T_O + 1, T_P, L)
