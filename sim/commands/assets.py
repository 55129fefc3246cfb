"""``uavtrack assets fetch [cn|nanotrack]``: download and verify the Color Names table or the NanoTrack weights."""

from __future__ import annotations

import argparse

NAME = "assets"


def register(subparsers) -> None:
    assets = subparsers.add_parser(NAME, help="manage downloaded data assets")
    assets_sub = assets.add_subparsers(dest="assets_command", required=True)
    fetch = assets_sub.add_parser("fetch", help="download and verify the Color Names table (cn) or the NanoTrack weights")
    fetch.add_argument("asset", nargs="?", choices=("cn", "nanotrack"), default="cn",
                       help="cn: the CNnorm table (default); nanotrack: the two NanoTrack v2 ONNX files")
    fetch.add_argument("--dest", help="destination: .npy file for cn, folder for nanotrack (default: the user cache)")
    fetch.add_argument("--url", help="alternative source: CNnorm.mat for cn, base URL of the two files for nanotrack")


def run(args: argparse.Namespace) -> int:
    """``assets fetch`` (the only subcommand)."""
    if args.asset == "nanotrack":
        from tracker.nanotrack import NANOTRACK_URL, fetch_weights

        path = fetch_weights(args.dest, url=args.url or NANOTRACK_URL)
        print(f"NanoTrack weights verified and stored in {path}")
        return 0
    from tracker.color_names import CN_TABLE_URL, fetch_cn_table

    path = fetch_cn_table(args.dest, url=args.url or CN_TABLE_URL)
    print(f"Color Names table verified and stored at {path}")
    return 0
