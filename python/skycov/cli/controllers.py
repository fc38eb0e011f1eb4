"""``skycov controllers``: tune the tilt controllers on the HARMONI default disturbance and print
the seed's Table 1 (residual, noise propagation, margins) and the off-load transient."""

from __future__ import annotations

import argparse

from .. import __version__
from .._validate import directory, number
from ..atmosphere import Atmosphere
from ..telescope import Telescope
from .common import bounded

#: longest simulated off-load transient (s): two of the seed's 300 s off-load periods
MAX_TRANSIENT_S = 600.0


def add_parser(sub) -> argparse.ArgumentParser:
    c = sub.add_parser(
        "controllers",
        help="tune the tilt controllers and print the seed's Table 1 (residual, noise propagation, margins)",
        description="Tune the integrator, ESO double stage, double integrator + lead, LQG + AR1, LQG + AR2 and the "
        "three cascaded-handover variants (seed §3.5, weight --gamma) as tilt controllers on "
        "the HARMONI default disturbance (ESO median turbulence + public ELT wind shake, tilt axis) through the "
        "hybrid ELT loop (WFS, DAC, latency, M4/M5 with low-pass split), minimising residual + propagated noise "
        "under gain/phase-margin constraints; print residual, noise propagation coefficient and margins, the "
        "peak residual on the M1-3 off-load transient, and optionally write RTF/NTF and transient plots.",
        epilog="Examples:\n  skycov controllers\n  skycov controllers --noise 3 --plot figs/\n"
        "  skycov controllers --windshake-rms 270   # the seed's wind-shake level",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    c.add_argument("--system", default="harmoni", help="system preset (default: harmoni)")
    c.add_argument("--noise", type=float, default=1.0, metavar="MAS",
                   help="measurement noise, mas rms per frame (default 1)")
    c.add_argument("--plot", metavar="DIR", help="write rtf_ntf.png, cascaded_rtf_ntf.png and transient.png into DIR")
    c.add_argument("--frame-rate", type=float, default=500.0, metavar="HZ", help="loop rate (default 500 Hz)")
    c.add_argument("--delay", type=float, default=2.0, metavar="FRAMES", help="total loop delay in frames (default 2)")
    c.add_argument("--low-pass", type=float, default=10.0, metavar="HZ", help="M5/M4 split frequency (default 10 Hz)")
    c.add_argument("--gamma", type=float, default=0.5, metavar="G",
                   help="cascaded handover weight of the telescope's tilt signal, 0..1 (default 1/2, as seed Fig. 9)")
    c.add_argument("--L0", type=float, default=None, metavar="M", help="outer scale (default 50 m, as in the seed)")
    c.add_argument("--zenith", type=float, default=0.0, metavar="DEG", help="zenith angle (default 0)")
    c.add_argument("--windshake-rms", type=float, default=None, metavar="MAS",
                   help="rescale the wind shake to this rms on its larger axis (default: the file's 173 mas)")
    c.add_argument("--min-gm", type=float, default=6.0, metavar="DB", help="minimum gain margin (default 6 dB)")
    c.add_argument("--min-pm", type=float, default=30.0, metavar="DEG", help="minimum phase margin (default 30 deg)")
    c.add_argument("--transient-amplitude", type=float, default=400.0, metavar="MAS", help="off-load step (400 mas)")
    c.add_argument("--transient-rise", type=float, default=0.5, metavar="S", help="off-load rise time (0.5 s)")
    c.add_argument("--transient-duration", type=float, default=3.0, metavar="S",
                   help=f"simulated time (3 s; at most {MAX_TRANSIENT_S:g} s)")
    c.set_defaults(func=run)
    return c

def _harmoni_tilt_disturbance(args, f):
    """Tilt-axis disturbance of the HARMONI default: ESO median turbulence (L0 from --L0,
    default 50 m as in the seed's Fig. 10) plus the public ELT wind shake."""
    from .. import psd

    atm = Atmosphere.eso_median(L0_m=args.L0 if args.L0 is not None else 50.0, zenith_deg=args.zenith)
    tel = Telescope.elt()
    turb = psd.turbulence_tilt(atm, tel, f)[1]
    ws = psd.windshake_elt(f, rms_mas=args.windshake_rms)[1]
    return atm, turb, ws


def _untuned(loop, f, dist, noise_var):
    from ..control import Tuned

    res, npc = loop.residual_variance(f, dist), loop.noise_propagation()
    return Tuned(loop.controller, loop, res, npc, res + noise_var * npc, loop.margins())


def run(args) -> int:
    import numpy as np

    from .. import control, psd

    if args.system.lower() != "harmoni":
        raise ValueError(f"invalid system = {args.system!r}: only 'harmoni' is bundled so far")
    # options first, before the tuning (seconds): the simulated transient's length bounds its
    # allocation (frames = duration × rate)
    bounded("--transient-duration", args.transient_duration, 0.0, MAX_TRANSIENT_S, "s")
    number("--noise", args.noise, lo=0.0, unit="mas rms per frame")
    out = directory("--plot", args.plot) if args.plot else None
    fs, delay = args.frame_rate, args.delay
    f = np.geomspace(1e-3, fs / 2, 3000)
    atm, turb, ws = _harmoni_tilt_disturbance(args, f)
    dist = turb + ws
    noise_var = args.noise**2
    mir = control.EltM4M5(low_pass_hz=args.low_pass)
    templates = [
        ("integrator", control.Integrator(0.3)),
        ("double stage (ESO-like)", None),
        ("double stage (tuned)", control.DoubleStage(0.4, 0.01)),
        ("double integrator + lead", control.DoubleIntegratorLead(0.05, 25.0, 5.0)),
        ("LQG + AR1", control.LQG.ar1(f, dist, fs, noise_var)),
        ("LQG + AR2", control.LQG.ar2(f, dist, fs, noise_var)),
        # seed Fig. 9: case 1 with the double integrator + lead, cases 2 and 3 with an integrator
        (f"cascaded 1 (g={args.gamma:g}, DI+lead)",
         control.CascadedHandover(1, control.DoubleIntegratorLead(0.05, 25.0, 5.0), args.gamma)),
        (f"cascaded 2 (g={args.gamma:g}, integ.)", control.CascadedHandover(2, control.Integrator(0.3), args.gamma)),
        (f"cascaded 3 (g={args.gamma:g}, integ.)", control.CascadedHandover(3, control.Integrator(0.3), args.gamma)),
    ]
    print(f"skycov {__version__} — tilt controllers, HARMONI default (seed Table 1 for our models)")
    print(f"  disturbance (tilt axis): turbulence {psd.rms(f, turb):.1f} mas rms ({atm.name}, L0 = {atm.L0_m:g} m), "
          f"wind shake {psd.rms(f, ws):.1f} mas rms (ELT, M2 wind 8 m/s)")
    print(f"  loop: {fs:g} Hz, {delay:g} frames delay, ELT M4/M5 with {args.low_pass:g} Hz low-pass; "
          f"noise {args.noise:g} mas rms per frame; tuned for GM >= {args.min_gm:g} dB, PM >= {args.min_pm:g} deg")
    print()
    head = (f"  {'controller':<28} {'residual':>9} {'noise prop.':>11} {'total':>8} {'gain margin':>17} "
            f"{'phase margin':>18}")
    print(head)
    print(f"  {'':<28} {'mas rms':>9} {'coefficient':>11} {'mas rms':>8}")
    tuned = {}
    for name, tpl in templates:
        if tpl is None:  # fixed design gains, not tuned (the seed's ESO double stage)
            t = _untuned(control.Loop(control.DoubleStage.eso_like(), fs, delay, mirrors=mir), f, dist, noise_var)
            tuned[name] = t
            m = t.margins
            print(f"  {name:<28} {np.sqrt(t.residual_var):>9.2f} {t.noise_propagation:>11.2f} "
                  f"{np.sqrt(t.total_var):>8.2f} {m.gain_db:>7.1f} dB@{m.gain_hz:>5.1f}Hz "
                  f"{m.phase_deg:>7.1f} deg@{m.phase_hz:>5.1f}Hz")
            continue
        try:
            t = control.tune(tpl, f, dist, noise_var, fs, delay, mirrors=mir, min_gain_margin_db=args.min_gm,
                             min_phase_margin_deg=args.min_pm)
        except ValueError as exc:
            print(f"  {name:<28} no feasible tuning: {exc}")
            continue
        tuned[name] = t
        m = t.margins
        drift = " (neutral mode)" if t.loop.neutral_modes() else ""
        print(f"  {name:<28} {np.sqrt(t.residual_var):>9.2f} {t.noise_propagation:>11.2f} {np.sqrt(t.total_var):>8.2f} "
              f"{m.gain_db:>7.1f} dB@{m.gain_hz:>5.1f}Hz {m.phase_deg:>7.1f} deg@{m.phase_hz:>5.1f}Hz{drift}")
    if any(t.loop.neutral_modes() for t in tuned.values()):
        print("  neutral mode: two integrators share M5 with nothing fixing their split; it drifts under noise "
              "(stroke, not residual)")
    print()
    x = psd.offload_transient(args.transient_duration, fs, amplitude_mas=args.transient_amplitude,
                              rise_s=args.transient_rise, period_s=300.0, start_s=0.5)
    print(f"  M1-3 off-load transient ({args.transient_amplitude:g} mas, raised-cosine rise "
          f"{args.transient_rise:g} s), "
          "noise-free:")
    series = {}
    for name, t in tuned.items():
        r, _ = t.loop.simulate(x)
        series[name] = r
        print(f"  {name:<28} peak residual {np.max(np.abs(r)):7.2f} mas")
    if out is not None:
        from .. import plots

        seq = {k: t.loop for k, t in tuned.items() if not k.startswith("cascaded")}
        cas = {k: t.loop for k, t in tuned.items() if k.startswith("cascaded") or k == "double integrator + lead"}
        p1 = plots.rtf_ntf(seq, out / "rtf_ntf.png")
        p2 = plots.rtf_ntf(cas, out / "cascaded_rtf_ntf.png")
        p3 = plots.transient(series, fs, out / "transient.png", disturbance=x)
        print(f"\n  wrote {p1}, {p2} and {p3}")
    return 0
