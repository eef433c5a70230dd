from bt_manip.cli import main

main()
