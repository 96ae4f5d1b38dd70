"""``e2e-course dataset-info DIR``: counts, strategy mix, label histograms, balance report."""


def run(args) -> int:
    from ..collect import dataset_info
    print(dataset_info(args.dir))
    return 0


def register(sub) -> None:
    p = sub.add_parser("dataset-info", help="summarise a recorded dataset")
    p.add_argument("dir")
    p.set_defaults(func=run)
