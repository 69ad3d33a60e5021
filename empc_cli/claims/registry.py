"""Every claim ``empc check`` evaluates, in thesis order."""

from empc_cli.studies.auv import claims as auv
from empc_cli.studies.pbr import claims as pbr
from empc_cli.studies.pe_mpc import claims as pe_mpc
from empc_cli.studies.unobservable import claims as unobservable

CLAIMS = [*auv.CLAIMS, *pe_mpc.CLAIMS, *pbr.CLAIMS, *unobservable.CLAIMS]
