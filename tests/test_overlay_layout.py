"""The compare overlay stays readable when one law diverges (issue 23, section 3): panels (b)
and (c) are scaled to the laws that held, the diverging law is marked off scale and in the key."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from synth.compare.overlay import draw_overlay
from synth.simulate.figures import pyplot
from synth.simulate.records import Failure, Trajectory


def _run(T, u, thhat, chi, failure=None):
    t = np.linspace(0.0, T, 401)
    sig = {"eps": 0.5 * np.exp(-t)[:, None], "beta2": 2.37 * np.exp(-t) + 0.03, "u": u(t)[:, None],
           "thhat": thhat(t)[:, None, None], "chi": chi(t)[:, None]}
    return SimpleNamespace(ok=failure is None, failure=failure,
                           trajectory=Trajectory(t=t, on_grid=np.ones(t.size, bool), signals=sig))


def test_one_diverging_law_does_not_flatten_the_others():
    calm = _run(2.0, lambda t: 3 * np.sin(5 * t), lambda t: 0.5 * (1 - np.exp(-t)), lambda t: 2 * (1 - np.exp(-t)))
    fail = Failure("law overflow", "a", 0.8, "u", "the control of agent a overflowed at t = 0.8 s")
    wild = _run(0.8, lambda t: -np.expm1(28.8 * t), lambda t: 40 * t, lambda t: 1 + 36 * t, failure=fail)
    fig = draw_overlay("case1", [("calm", calm), ("wild", wild)], ("a",))
    ax_e, ax_u, ax_s = fig.axes[:3]
    assert ax_u.get_ylim()[1] < 100 and ax_u.get_ylim()[0] > -100        # |u| of the calm law: 3 (wild: 1e10)
    assert 1.5 < ax_s.get_ylim()[1] < 5                                  # chi of the calm law: 2 (wild: 29.8)
    keys = [t.get_text() for t in fig.legends[0].get_texts()]
    assert keys == ["calm", "wild (broke at t = 0.8 s, off scale)"], keys
    assert any(ln.get_gid() == "off-scale" for ln in ax_u.get_lines())
    assert any(ln.get_gid() == "law-stopped" and set(ln.get_xdata()) == {0.8} for ln in ax_e.get_lines())
    pyplot().close(fig)


def test_a_held_law_decades_above_the_others_is_drawn_off_scale_too():
    # The paper's law on case 1 holds with |u| = 3.5e10 while the other laws stay below 100.
    mk = lambda a: _run(2.0, lambda t: a * np.sin(5 * t), lambda t: 0 * t + 0.5, lambda t: 0 * t)  # noqa: E731
    fig = draw_overlay("case1", [("paper", mk(3.5e10)), ("b", mk(20.0)), ("c", mk(30.0))], ("a",))
    assert fig.axes[1].get_ylim()[1] < 1e3
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["paper (off scale)", "b", "c"]
    pyplot().close(fig)


def test_laws_alike_keep_one_scale_over_all():
    mk = lambda a: _run(2.0, lambda t: a * np.sin(5 * t), lambda t: 0 * t + a, lambda t: 0 * t)   # noqa: E731
    fig = draw_overlay("case1", [("a", mk(3.0)), ("b", mk(5.0))], ("a",))
    assert fig.axes[2].get_ylim()[1] >= 5.0
    assert not any(ln.get_gid() == "off-scale" for ax in fig.axes for ln in ax.get_lines())
    pyplot().close(fig)


def test_each_laws_u_max_is_drawn_on_the_u_panel():
    mk = lambda a: _run(2.0, lambda t: a * np.sin(5 * t), lambda t: 0 * t + 0.5, lambda t: 0 * t)  # noqa: E731
    fig = draw_overlay("case1", [("a", mk(3.0)), ("b", mk(5.0))], ("a",), limits=[(10.0,), (10.0,)])
    flat = sorted(float(ln.get_ydata()[0]) for ln in fig.axes[1].get_lines() if ln.get_linestyle() == "-.")
    assert flat == [-10.0, 10.0]
    pyplot().close(fig)


def test_the_true_theta_is_drawn_beside_the_estimates():
    mk = lambda a: _run(2.0, lambda t: a * np.sin(5 * t), lambda t: 0 * t + 0.5, lambda t: 0 * t)  # noqa: E731
    fig = draw_overlay("case1", [("a", mk(3.0)), ("b", mk(5.0))], ("a",), theta=((0.7,),))
    ax_s = fig.axes[2]
    assert [float(ln.get_ydata()[0]) for ln in ax_s.get_lines() if ln.get_gid() == "true-theta"] == [0.7]
    assert "true" in ax_s.get_ylabel()
    pyplot().close(fig)
