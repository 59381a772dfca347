"""``python -m csm_client submit --gamma G --y Y --phi PHI [--target T] [--wait]``: submits a
job, optionally waits for it and prints its coefficients as CSV rows."""

import argparse
import csv
import sys

from . import Client, CsmError, JobFailed


def main(argv=None):
    p = argparse.ArgumentParser(prog="csm-py", description=__doc__)
    p.add_argument("--server", help="server URL (default $CSM_SERVER or http://127.0.0.1:8080)")
    p.add_argument("--token", help="client bearer token (default $CSM_CLIENT_TOKEN)")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("submit", help="submit a job")
    s.add_argument("--gamma", type=float, required=True, help="a/b in [0, 1]")
    s.add_argument("--y", type=float, required=True, help="kappa b in [0, inf] ('inf' accepted)")
    s.add_argument("--phi", type=float, required=True, help="volume fraction in (0, 0.55]")
    s.add_argument("--target", type=float, default=0.01, help="relative total error sqrt(stderr^2 + systematic^2)/|value| aimed at")
    s.add_argument("--seed", type=int)
    s.add_argument("--wait", action="store_true", help="wait and print the coefficients")
    s.add_argument("--timeout", type=float, help="seconds to wait at most")
    r = sub.add_parser("rows", help="print the coefficients of a finished job")
    r.add_argument("job", type=int)
    args = p.parse_args(argv)
    client = Client(args.server, args.token)
    try:
        if args.command == "submit":
            job = client.submit(args.gamma, args.y, args.phi, target=args.target, seed=args.seed)
            print(f"job {job}", file=sys.stderr)
            if not args.wait:
                print(job)
                return 0
            client.wait(job, timeout=args.timeout)
        else:
            job = args.job
        rows = client.rows(job)
        w = csv.DictWriter(sys.stdout, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
        return 0
    except (CsmError, JobFailed, TimeoutError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
