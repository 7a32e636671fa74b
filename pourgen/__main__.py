from pourgen.cli import main

main()
