"""Every claim ``empc check`` evaluates, in thesis order."""

from empc_cli.claims import auv, unobservable

CLAIMS = [*auv.CLAIMS, *unobservable.CLAIMS]
