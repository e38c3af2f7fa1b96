from agbot.cli import main

raise SystemExit(main())
