from shapeclone.cli import console

console()
