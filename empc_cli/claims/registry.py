"""Every claim ``empc check`` evaluates, in thesis order."""

from empc_cli.claims import auv, pbr, pe_mpc, unobservable

CLAIMS = [*auv.CLAIMS, *pe_mpc.CLAIMS, *pbr.CLAIMS, *unobservable.CLAIMS]
