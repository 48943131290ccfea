# specl2 CLI
