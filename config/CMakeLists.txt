install(FILES scancelld.json DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/scancell)
