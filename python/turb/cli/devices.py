"""``turb devices``: the OpenCL devices."""


def add_parser(subparsers):
    p = subparsers.add_parser("devices", help="list OpenCL devices")
    p.set_defaults(func=run)
    return p


def run(args):
    from ..device import devices
    for line in devices():
        print(line)
    return 0
