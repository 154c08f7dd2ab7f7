from vkbd.cli import main

main()
