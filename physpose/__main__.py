from physpose.cli.main import entry

entry()
