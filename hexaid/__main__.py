from hexaid.cli import console_main

console_main()
