from dlpprep.cli import main

main()
