from savibench.cli import main

main()
