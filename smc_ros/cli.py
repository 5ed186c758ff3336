"""``smc-ros``: the command-line front end.

    smc-ros demo [--duration S] [--out DIR] ...   the one-process ROS loop with its run dir
"""

import sys

COMMANDS = ('demo',)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(__doc__.strip())
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd == 'demo':
        from smc_ros import demo
        demo.main(rest)
        return 0
    print(f'smc-ros: unknown command {cmd!r}; commands: {", ".join(COMMANDS)}', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
