from fcstack.cli import main

raise SystemExit(main())
