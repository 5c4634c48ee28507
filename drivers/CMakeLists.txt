# drivers/: device interfaces and their real implementations (issue 6). Nothing is built here yet.
