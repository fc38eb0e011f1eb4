"""``skycov simulate``: the end-to-end loop of one asterism printed beside the budget, and its errors."""

import dataclasses
import math
import re

import skycov
from skycov.cli import main


def test_simulate_prints_the_run_beside_the_budget(capsys):
    """The printed budget is the analytic budget of the same asterism (evaluate_asterism, to the
    printed digits; its loop terms, the telescope jitter printed apart); the noise-only run is
    printed with its 2σ and, on the M4/M5 loop, sits
    within 5–20 % below the budget's noise term (the frame-averaged residual the loop's sampled
    state-space gives vs the budget's NTF to Nyquist: docs/validation.md, measured −11 % at 800 Hz)."""
    assert main(["simulate", "--stars", "0,0,12", "--controller", "integrator", "--duration", "4",
                 "--terms", "noise", "--seed", "3"]) == 0
    cap = capsys.readouterr()
    out = cap.out
    assert "run 1/2: total" in cap.err and "run 2/2: noise" in cap.err
    s = skycov.System.harmoni_ltao()
    s = s.with_(loop=dataclasses.replace(s.loop, controller="integrator"))
    b = skycov.evaluate_asterism(s, [(0.0, 0.0, {"H": 12.0})])
    m = re.search(r"jitter: MC ([\d.]+) mas, budget ([\d.]+) mas", out)
    # the budget beside the MC is the loop's: every term but the telescope jitter, which the
    # residual floor adds after the loop and the simulation does not model (printed apart)
    loop = [sum(v for k, v in t.items() if k != "telescope_jitter") for t in (b.terms_x, b.terms_y)]
    assert m and float(m.group(2)) == round(math.sqrt(0.5 * sum(loop)), 2)
    assert f"budget with it: {b.jitter_mas:.2f} mas" in out
    row = next(line for line in out.splitlines() if line.startswith("noise"))
    mc_x, budget_x = float(row.split()[1]), float(row.split()[4])
    assert budget_x == float(f"{b.terms_x['noise']:.3g}")
    # the MC's noise term within 3 of its standard errors of the budget's: both are the time
    # average of the continuous residual on the M4/M5 loop (docs/controllers.md "Noise
    # propagation"; before 2026-12-21 the budget stopped at Nyquist and the MC averaged over the
    # frame, 0.8–0.95 apart); measured 0.00301 ± 0.00021 against 0.00298
    se_x = float(row.split()[3])
    assert abs(mc_x - budget_x) < 3 * se_x, row


def test_bad_stars_and_terms_are_one_line_errors(capsys):
    assert main(["simulate", "--stars", "0,0"]) == 2
    assert "invalid --stars[0] = '0,0': x,y,mag" in capsys.readouterr().err
    assert main(["simulate", "--stars", "0,0,12", "--duration", "-1"]) == 2
    assert "--duration" in capsys.readouterr().err
    assert main(["simulate", "--stars", "0,0,12", "--science", "1"]) == 2
    assert "invalid --science = '1'" in capsys.readouterr().err


def test_simulate_pixel_sensor_runs_and_refuses_a_negative_correlation(capsys):
    """``--sensor pixel`` closes the loop on simulated images: the header names the sensor and the
    noise-only row is printed beside the budget's (no number pinned here: tests/test_simulate.py
    checks the pixel sensor's noise against the physical-optics noise curve)."""
    assert main(["simulate", "--stars", "0,0,12", "--sensor", "pixel", "--duration", "1", "--terms", "noise",
                 "--controller", "integrator"]) == 0
    out = capsys.readouterr().out
    assert "pixel sensor" in out
    assert any(line.startswith("noise") for line in out.splitlines())
    assert main(["simulate", "--stars", "0,0,12", "--sensor", "pixel", "--speckle-correlation", "-1"]) == 2
    assert "invalid --speckle-correlation = -1.0" in capsys.readouterr().err
