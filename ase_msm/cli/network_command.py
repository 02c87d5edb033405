"""``ase-msm network OUT.npz``: build a free or periodic network (the options of a scene's
``[network]``) with its stiffness table (Eq. 15) and save it for ``ase-msm elastic``,
``ase gui`` (``ase.io.read``) and scenes (``network.kind = "file"``)."""
import argparse
import time

from ..scenes.spec import NetworkSpec, scene_from_dict
from .args import (
    add_common_options,
    finite_float,
    network_output,
    poisson_ratio,
    positive_float,
    positive_int,
    seed,
)


def add_command(sub):
    """Register ``network`` on the ``ase-msm`` subparsers."""
    defaults = NetworkSpec()
    summary = "build a random or lattice network, free or periodic, with its stiffness table, and save it (.npz)"
    net = sub.add_parser("network", help=summary, description=summary,
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common_options(net)
    net.set_defaults(run=network_command, outputs=("path",), command_parser=net)
    net.add_argument("path", type=network_output, help="the network file to write (.npz; refused if it exists "
                     "unless --overwrite)")
    net.add_argument("--kind", choices=("random", "lattice"), default="random",
                     help="random sequential addition (the paper's) or a cubic lattice")
    net.add_argument("--box", type=positive_float, nargs=3, default=defaults.box, metavar=("X", "Y", "Z"),
                     help="random: box lengths, Å")
    net.add_argument("--min-dist", type=positive_float, default=defaults.min_dist, help="random: node spacing, Å")
    net.add_argument("--cutoff", type=positive_float, default=defaults.cutoff, help="random: spring cutoff, Å")
    net.add_argument("--seed", type=seed, default=defaults.seed, help="random: seed")
    net.add_argument("--max-rejections", type=positive_int, default=defaults.max_rejections,
                     help="random: stop after this many consecutive rejected candidates")
    net.add_argument("--shape", type=positive_int, nargs=3, default=defaults.shape, metavar=("NX", "NY", "NZ"),
                     help="lattice: nodes along x, y, z")
    net.add_argument("--spacing", type=positive_float, default=defaults.spacing, help="lattice: spacing, Å")
    net.add_argument("--angle", type=finite_float, default=defaults.angle,
                     help="lattice: turned about z by this many degrees and cut to the box (free only)")
    net.add_argument("--pbc", action="store_true", help="periodic: springs across the box, every node inner")
    net.add_argument("--K", type=positive_float, default=100.0, help="bulk modulus of the stiffness table, eV/Å^3")
    net.add_argument("--nu", type=poisson_ratio, default=0.25, help="Poisson ratio (its D is stored in the file)")
    net.add_argument("--rule", choices=("k", "kL"), default="k", help="Eq. 15: k or kL constant")
    net.add_argument("--memory-limit", type=positive_float, metavar="GB",
                     help="build even if the estimated peak memory exceeds the free memory, up to GB")


def network_command(args):
    from ..scenes.effects import build_network
    from ..scenes.plan import check_memory, estimate, size
    from ..scenes.spec import SceneError, material_of

    spec = dict(kind=args.kind, box=list(args.box), min_dist=args.min_dist, cutoff=args.cutoff, seed=args.seed,
                max_rejections=args.max_rejections, shape=list(args.shape), spacing=args.spacing, pbc=args.pbc,
                angle=args.angle)
    try:
        scene = scene_from_dict(dict(name=f"network {args.path}", outputs=["kl_score"], network=spec,
                                     material=dict(K=args.K, nu=args.nu),
                                     stiffness=dict(variant=f"{args.rule} const"),
                                     limits=dict(memory_gb=args.memory_limit or 0.0)), "ase-msm network")
        nodes, springs = size(scene)
        seconds = sum(t for name, t in estimate(scene) if name in ("network", "stiffness"))
        peak = check_memory(scene)
        print(f"building {'a periodic' if args.pbc else 'a free'} {args.kind} network: ~{nodes} nodes, ~{springs} "
              f"springs, estimated ~{seconds:.2g} s and ~{peak / 1e9:.2g} GB", flush=True)
        t0 = time.perf_counter()
        network = build_network(scene.network)
        material = material_of(scene)
        table = network.with_stiffness(material, args.rule)  # Eq. 15 over the bulk region (periodic: all springs)
    except (SceneError, ValueError) as error:  # a box too small for the cutoff, or with no bulk for Eq. 15
        args.command_parser.error(str(error))
    network.save(args.path, overwrite=args.overwrite, D=material.D, springs=table)
    print(f"{len(network)} nodes, {len(table)} springs, {network.springs_per_inner_node:.2f} springs per inner node; "
          f"{args.rule} const for K = {args.K:g} eV/Å^3, nu = {args.nu:g} (D = {material.D:.6g} stored); "
          f"{time.perf_counter() - t0:.2f} s")
    print(f"wrote {args.path} (ase gui {args.path}; ase-msm elastic {args.path} for a periodic one; "
          f"network.kind = \"file\", network.path = \"{args.path}\" in a scene)")
    return 0
