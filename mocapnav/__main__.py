from mocapnav.cli import main

raise SystemExit(main())
