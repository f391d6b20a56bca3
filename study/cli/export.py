"""``gearsweep export DATASET --netcdf FILE``: the dataset as labelled netCDF."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console


def run(args: argparse.Namespace) -> int:
    """``gearsweep export DATASET --netcdf FILE``."""
    from gearsweep.study.dataset import netcdf

    out = Path(args.netcdf)
    if not out.parent.is_dir():
        raise InputError(f"--netcdf {out}: the folder {out.parent} does not exist")
    netcdf.export_netcdf(args.dataset, out, layout=args.layout)
    console.note(f"wrote {out}")
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep export``."""
    ex = sub.add_parser(
        "export",
        help="the dataset as a labelled netCDF file (xarray)",
        description="Grid axes and replicate as dimensions, statistics and drawn parameters "
        "as variables with units (gearsweep.open_dataset), written part by part: memory "
        "holds one part of the dataset, not the whole table.",
    )
    ex.add_argument("dataset", metavar="DATASET")
    ex.add_argument("--netcdf", metavar="FILE.nc", required=True, help="output file")
    ex.add_argument(
        "--layout",
        choices=("padded", "stacked"),
        default="padded",
        help="padded (default): grid axes x replicate, missing instances NaN; stacked: one "
        "instance dimension, grid values, cell and replicate as coordinates, no padding",
    )
    ex.set_defaults(func=run)
