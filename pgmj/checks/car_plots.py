"""The PNGs of `pgmj validate car`: steady circles and the skid pad per tyre, and the KS model's limits."""

import math

import numpy as np

from pgmj.rendering.figures import subplots
from pgmj.training.files import atomic_save_figure


def tyre_plots(out, tyre, grid, pad, mu_g):
    """circles_<tyre>.png (the circle errors against a_y) and skid_pad_<tyre>.png."""
    from pgmj.checks.car_measure import CAR
    fig, ax = subplots(figsize=(6, 4))
    if tyre == "rigid":
        ax.semilogy([c.lateral_accel for c in grid], [max(abs(c.radius_error) * 100, 1e-6) for c in grid], "o",
                    label="|radius / (L/tan φ) − 1|")
        ax.axhline(0.2, c="k", lw=0.8, label="0.2 % goal")
    else:
        ay = [c.single_track_lateral_accel for c in grid]
        ax.semilogy(ay, [max(abs(c.yaw_rate_error_single_track) * 100, 1e-6) for c in grid], "o",
                    label="|yaw rate / ST steady state − 1|")
        ax.semilogy(ay, [max(100 * c.sideslip_allowance_used / 10, 1e-6) for c in grid], "s", mfc="none",
                    label="rear sideslip error / max(ST's, 1°)")
        ax.axhline(2.0, c="k", lw=0.8, label="2 % goal")
    ax.axvline(mu_g, ls=":", c="r", label="μg")
    ax.set(xlabel="lateral acceleration (m/s²)", ylabel="error (%)", title=f"Steady circles, {tyre} tyre")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, out / f"circles_{tyre}.png", dpi=120)

    fig, (ax, ax_r) = subplots(1, 2, figsize=(11, 4))
    ax_r.plot(pad["speed_ref"], pad["radius"], label="car")
    ax_r.plot(pad["speed_ref"], pad["radius_kinematic"], "k--", label="kinematic bicycle")
    ax_r.set(xlabel="reference speed (m/s)", ylabel="rear-axle path radius (m)", ylim=(0, 3),
             title=f"Skid pad radius, {tyre} tyre")
    ax_r.legend()
    ax.plot(pad["speed_ref"], pad["lateral_accel"], lw=0.6, label="car CoM a_y (0.2 s)")
    ax.plot(pad["speed_ref"], pad["lateral_accel_held"], label="car CoM a_y (1 s)")
    ax.axhline(mu_g, c="r", ls=":", label="μg")
    ax.axhline(pad["plateau"], c="C1", lw=0.8, label=f"plateau {pad['plateau'] / mu_g:.3f} μg")
    ax.plot(pad["speed_ref"], pad["speed_ref"] ** 2 / (CAR.wheelbase / math.tan(CAR.steer_max)), "k--", lw=0.8,
            label="kinematic s²/ρ")
    ax.set(xlabel="reference speed (m/s)", ylabel="lateral acceleration (m/s²)", ylim=(0, 2 * mu_g),
           title=f"Skid pad, full lock, {tyre} tyre")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, out / f"skid_pad_{tyre}.png", dpi=120)


def ks_limits_plot(out, tables, mu_g, limit):
    """manoeuvres.png: the KS model's RMS path error against peak a_y/(μg), one series per tyre,
    with Polack et al.'s 0.5·μg line and the 1 cm/m line."""
    fig, ax = subplots(figsize=(7, 4.5))
    for (tyre, table), marker in zip(tables.items(), "os"):
        x = np.array([m.peak_lateral_accel / mu_g for m in table])
        ax.semilogy(x, [max(m.kinematic_cm_per_m, 1e-4) for m in table], marker, mfc="none",
                    label=f"KS vs car, {tyre} tyre")
    ax.axvline(0.5, ls="-.", c="m", label="0.5 μg (Polack et al. 2017)")
    ax.axvline(1.0, ls=":", c="r", label="μg")
    ax.axhline(limit, c="k", lw=0.8, label=f"{limit:g} cm/m")
    ax.set(xlabel="peak lateral acceleration of the car / μg", ylabel="KS RMS position error (cm per m)",
           title="Where the kinematic bicycle holds")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, out / "manoeuvres.png", dpi=120)


def handling_plot(out, car_curve, reference_curve, mu_g):
    """handling_slip.png: the skid pad's handling diagram, a_y/(μg) against φ − L/R, the slip car's and the
    single track's with saturating tyres (`pgmj.reference.single_track`) up to their breakaway."""
    fig, ax = subplots(figsize=(6.5, 4.5))
    for (excess, ay), label, style in ((car_curve, "MuJoCo slip car", "-"),
                                       (reference_curve, "single track, saturating tyres", "--")):
        ax.plot(np.degrees(excess), ay / mu_g, style, label=label)
    ax.axhline(1.0, ls=":", c="r", label="μg")
    ax.set(xlabel="φ − L/R (°), R the rear axle's path radius", ylabel="lateral acceleration / μg",
           title="Handling diagram: skid pad at full lock, +0.25 m/s²", ylim=(0, 1.1))
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, out / "handling_slip.png", dpi=120)
