"""Every claim ``empc check`` evaluates, in thesis order."""

from empc_cli.claims import unobservable

CLAIMS = [*unobservable.CLAIMS]
