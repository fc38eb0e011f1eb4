"""``skycov coverage``: sky coverage of random star fields (or a catalogue): best asterism per
field, statistics, the parquet dataset and coverage.png."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from .. import __version__
from .._validate import bad, directory, number, pair, positive, seed, whole
from .common import add_floor_option, load_system

#: how long to wait for a dask scheduler before giving up by name
SCHEDULER_TIMEOUT_S = 10.0


def add_parser(sub) -> argparse.ArgumentParser:
    v = sub.add_parser(
        "coverage",
        help="sky coverage of random star fields: best asterism per field, statistics, parquet, plot",
        description="Draw random star fields from the bundled Besançon star counts (galactic latitude --latitude, "
        "field radius --radius), find the best asterism of each field (keep-out merging, the 8 brightest usable "
        "stars, every asterism of 1 to 3 stars, frame rate and controller chosen per asterism), and print the "
        "coverage: the fraction of fields whose tip/tilt jitter is below a threshold. With --out, writes a "
        "resumable parquet dataset (one part per chunk, configuration in the schema metadata) and coverage.png. "
        "With no arguments: HARMONI LTAO at the galactic pole, 100 000 fields. Every field also gets the science "
        "PSF's Strehl and ensquared energy ([science] bands and spaxel, with the field's LO jitter ellipse): "
        "--metric strehl or ee reports the coverage as the fraction of fields at or above a Strehl / energy "
        "threshold instead.",
        epilog="Examples:\n  skycov coverage\n  skycov coverage --fields 1000000 --out runs/ngp --threads 2\n"
        "  skycov coverage --latitude 30 --seed 7 --system my_system.toml\n"
        "  skycov coverage --metric strehl --band K   # fraction of fields with Strehl_K >= 0.1 ... 0.7\n"
        "  skycov coverage --metric ee --band H --out runs/ngp --detail-fields 50   # + every asterism of 50 fields",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    v.add_argument("--system", default="harmoni", metavar="harmoni|FILE.toml", help="system (default: HARMONI LTAO)")
    add_floor_option(v)
    v.add_argument("--fields", type=int, default=None, metavar="N",
                   help="number of random fields (default 100000; not with --stratify or --pointing)")
    v.add_argument("--seed", type=int, default=None, metavar="S",
                   help="random seed 0 ... 2**64-1 (default 0): field k of seed S is reproducible")
    v.add_argument("--latitude", type=float, default=None, metavar="B",
                   help="galactic latitude in degrees, |B| >= 30 (default 90: the pole; not with --catalogue)")
    v.add_argument("--radius", type=float, default=None, metavar="ARCSEC",
                   help="field radius (default: the system's technical field, 60'' for HARMONI)")
    v.add_argument("--inner-radius", type=float, default=0.0, metavar="ARCSEC",
                   help="inner radius of an annular field (default 0: a disk)")
    v.add_argument("--catalogue", metavar="FILE",
                   help="real star list (FITS, VOTable, ECSV, CSV, parquet): one field per --pointing, or random "
                   "fields drawn from it when it has no positions (give --area)")
    v.add_argument("--preset", choices=("2mass", "gaia", "besancon", "trilegal"),
                   help="column conventions of the catalogue (docs/coverage.md)")
    v.add_argument("--pointing", action="append", metavar="LON,LAT",
                   help="field centre in degrees in the catalogue's frame (repeatable; default: its centre)")
    v.add_argument("--area", type=float, default=None, metavar="DEG2",
                   help="solid angle covered by a catalogue without positions (TRILEGAL, Besançon lists)")
    v.add_argument("--stratify", type=int, default=None, metavar="N",
                   help="stratified sampling: N fields for every number of stars, Poisson-weighted")
    v.add_argument("--out", metavar="DIR", help="write the parquet dataset and coverage.png into DIR (resumable)")
    v.add_argument("--details", action="store_true",
                   help="with --out, also write the stars of every field (DIR/stars/)")
    v.add_argument("--metric", choices=("jitter", "strehl", "ee"), default="jitter",
                   help="what the coverage counts: jitter <= 1, 2, 3, 5, 10 mas (default); strehl >= 0.1, 0.2, 0.3, "
                   "0.5, 0.7 or ee (energy in the [science] spaxel, 10 mas for HARMONI) >= 0.05, 0.1, 0.15, 0.2, 0.3 "
                   "in --band, the science PSF convolved with each field's jitter")
    v.add_argument("--band", default=None, metavar="B",
                   help="science band of --metric strehl/ee, one of the system's [science] bands (HARMONI: H, K; "
                   "default the last, K)")
    v.add_argument("--detail-fields", type=int, default=None, metavar="K",
                   help="also evaluate every asterism the search considers in the first K fields (field_id, "
                   "star_ids, terms, chosen): result.details and, with --out, DIR/details/")
    v.add_argument("--threads", type=int, default=None, metavar="T",
                   help="worker threads (default: all cores; not with --scheduler: its workers have their own)")
    v.add_argument("--chunk", type=int, default=20_000, metavar="N", help="fields per chunk / parquet part")
    v.add_argument("--scheduler", metavar="ADDRESS",
                   help="dask.distributed scheduler address: spread the chunks over its workers (pip install "
                   "'skycov[dask]'); the result is identical to a local run")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    v.set_defaults(func=run)
    return v

def parse_pointing(text: str) -> tuple[float, float]:
    """``LON,LAT`` (degrees) of one --pointing."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return pair("--pointing", [float(v) for v in parts], "")
    except ValueError:
        raise bad("--pointing", text, "LON,LAT: two numbers in degrees, e.g. 150.0,2.0") from None


def connect(address: str):
    """A dask.distributed client of the scheduler at ``address``, or a named error after
    SCHEDULER_TIMEOUT_S."""
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("invalid --scheduler: dask.distributed is not installed "
                         "(pip install 'skycov[dask]')") from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise bad("--scheduler", address, f"no dask scheduler answered there within {SCHEDULER_TIMEOUT_S:g} s "
                  f"({type(exc).__name__}); give the address a running scheduler prints, "
                  "e.g. tcp://host:8786") from None


def check_options(args) -> None:
    """Each option by name, and the combinations where one would be ignored (refused, not
    dropped without a word): cheap, before anything is loaded or prepared."""
    given = {k: getattr(args, k) is not None for k in ("fields", "seed", "latitude", "area", "preset")}
    if args.threads is not None:
        whole("--threads", args.threads, lo=1)
        if args.scheduler:
            raise bad("--threads", args.threads, "not with --scheduler (the dask workers set their own threads)")
    if given["fields"]:
        whole("--fields", args.fields, lo=1)
        if args.stratify is not None:
            raise bad("--fields", args.fields, "not with --stratify (the number of fields is N per stratum)")
        if args.pointing:
            raise bad("--fields", args.fields, "not with --pointing (one field per pointing)")
    if given["seed"]:
        seed("--seed", args.seed)
    if args.catalogue:
        if given["latitude"]:
            raise bad("--latitude", args.latitude, "not with --catalogue (its stars are used, not the star counts)")
    else:
        for opt in ("area", "preset"):
            if given[opt]:
                raise bad(f"--{opt}", getattr(args, opt), "only with --catalogue")
        if args.pointing:
            raise bad("--pointing", ",".join(args.pointing), "only with --catalogue (a star list with positions)")
    if args.stratify is not None:
        whole("--stratify", args.stratify, lo=1, what="a whole number ≥ 1 of fields per stratum")
        if args.catalogue:
            raise bad("--stratify", args.stratify, "not with --catalogue (strata come from the star-count model)")
    if args.radius is not None:
        positive("--radius", args.radius, unit="arcsec")
    number("--inner-radius", args.inner_radius, lo=0.0, unit="arcsec")
    from ..coverage.run import MAX_CHUNK, MAX_DETAIL_FIELDS

    whole("--chunk", args.chunk, lo=1, hi=MAX_CHUNK)
    if args.details and not args.out:
        raise bad("--details", True, "only with --out (the star tables are written into the dataset)")
    if args.band is not None and args.metric == "jitter":
        raise bad("--band", args.band, "only with --metric strehl or ee (the jitter has no band)")
    if args.detail_fields is not None:
        whole("--detail-fields", args.detail_fields, lo=1, hi=MAX_DETAIL_FIELDS,
              what=f"a whole number of fields 1 … {MAX_DETAIL_FIELDS}")


def check_catalogue(args, catalogue) -> None:
    if catalogue.has_positions:
        if args.area is not None:
            raise bad("--area", args.area, f"only for a catalogue without positions ({catalogue.source} has them)")
        if args.seed is not None:
            raise bad("--seed", args.seed, "not with a catalogue that has positions (its fields are not random)")
        if args.inner_radius:
            raise bad("--inner-radius", args.inner_radius,
                      "not with a catalogue that has positions (its fields are disks around the pointings)")
    elif args.pointing:
        raise bad("--pointing", ",".join(args.pointing),
                  f"only with a catalogue that has positions ({catalogue.source} has none)")


def run(args) -> int:
    # every option is checked before the preparation (seconds)
    pointings = [parse_pointing(p) for p in args.pointing] if args.pointing else None
    check_options(args)
    if args.threads is not None:
        # the Rust thread pool reads this once, at its first use in this process
        os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    from ..coverage import run_coverage
    from ..coverage.dataset import prepare_out_dir
    from ..coverage.run import configure

    if args.out:
        directory("--out", args.out)
    system = load_system(args)
    catalogue = None
    if args.catalogue:
        from ..catalogue import Catalogue

        catalogue = Catalogue.read(args.catalogue, preset=args.preset, area_deg2=args.area)
        check_catalogue(args, catalogue)
    kw = dict(n_fields=100_000 if args.fields is None else args.fields, seed=args.seed or 0,
              latitude_deg=args.latitude, out_dir=args.out, catalogue=catalogue, pointings=pointings,
              radius_arcsec=args.radius, inner_radius_arcsec=args.inner_radius, chunk_size=args.chunk,
              stratify=args.stratify, details=args.details, detail_fields=args.detail_fields)
    if args.metric != "jitter" and args.band is not None and args.band not in system.science.bands:
        raise bad("--band", args.band, f"one of the system's [science] bands: {', '.join(system.science.bands)}")
    cfg = configure(system, **kw)
    # the directory's lock, marker and parts, checked before the preparation; the lock is held from
    # here to the end of the run (run_coverage re-enters it)
    lock = prepare_out_dir(args.out, cfg, key="--out", write_marker=False) if args.out else None
    client = None
    try:
        client = connect(args.scheduler) if args.scheduler else None
        t0 = time.perf_counter()
        print(f"skycov {__version__} — sky coverage, {system!r}")
        system.prepared()
        print(f"  prepared the system (PSDs, covariance and controller tables) in {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        print(f"  {cfg['n_fields']:,} fields at b = {cfg['latitude_deg']:g} deg, radius "
              f"{cfg['radius_arcsec']:g}'', seed {cfg['seed']}")
        if catalogue is not None:
            rep = catalogue.report
            print(f"  catalogue {catalogue.source}: {rep['rows']:,} rows, {rep['dropped_bad_position']:,} dropped for "
                  f"a bad position; absent magnitudes {rep['absent_magnitudes']}")
        res = run_coverage(system, **kw, progress=not args.no_progress, client=client)
    finally:
        if client is not None:
            client.close()
        if lock is not None:
            lock.release()
    dt = time.perf_counter() - t0
    s = res.summary()
    print(f"\n  {s['n_fields']:,} fields in {dt:.1f} s ({s['n_fields'] / dt:,.0f} fields/s)")
    print(f"  fields with a usable star: {100 * s['fraction_valid']:.1f} %; "
          f"median jitter {s['median_jitter_mas']:.2f} mas")
    if args.metric == "jitter":
        print("  coverage (jitter <= threshold, one axis), 95 % interval:")
        for t, (c, lo, hi) in s["coverage"].items():
            print(f"    <= {t:>4g} mas: {100 * c:5.1f} %  [{100 * lo:.1f}, {100 * hi:.1f}]")
    else:
        ms = res.metric_summary(args.metric, args.band)
        name = {"strehl": "Strehl", "ee": f"energy in a {system.science.spaxel_mas:g} mas spaxel"}[args.metric]
        print(f"  coverage ({name} in {ms['band']} >= threshold, the science PSF with each field's jitter), "
              f"95 % interval; median {ms['median']:.3f}:")
        for t, (c, lo, hi) in ms["coverage"].items():
            print(f"    >= {t:>4g}: {100 * c:5.1f} %  [{100 * lo:.1f}, {100 * hi:.1f}]")
    if res.dropped and any(res.dropped.values()):
        print(f"  stars dropped for lacking a sensed magnitude: {res.dropped}")
    print("  asterism size of the best asterism: " + ", ".join(f"{k} NGS {100 * v:.1f} %"
                                                             for k, v in s["by_n_ngs"].items()))
    m = res.coverage_vs_magnitude([16.0, 17.0, 18.0, 19.0, 20.0])
    print("  seed Fig. 11 style — fields whose best asterism's star has H <= m (Poisson P(>= 1 star)):")
    for mh, c, p in zip(m["mag_H"].to_pylist(), m["coverage"].to_pylist(), m["p_at_least_one_star"].to_pylist(),
                        strict=True):
        print(f"    H <= {mh:g}: {100 * c:5.1f} %  ({100 * p:.1f} %)")
    print("  seed: about 70 % at the galactic pole over 1' radius (its Fig. 11); see docs/coverage.md")
    if args.out:
        p = res.plot(Path(args.out) / "coverage.png", metric=args.metric, band=args.band)
        print(f"\n  wrote the parquet dataset {args.out}/fields/ and {p}")
    if res.details is not None:
        d = res.details
        print(f"  per-asterism details: {d.num_rows:,} asterisms of {len(set(d['field_id'].to_pylist())):,} fields"
              + (f" in {args.out}/details/" if args.out else ""))
    return 0
