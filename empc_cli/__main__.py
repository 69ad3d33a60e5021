from empc_cli.cli import main

main()
