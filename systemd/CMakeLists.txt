# The unit names the installed binary's path; the copy installed gets this build's prefix.
file(READ scancelld.service unit_text)
string(REPLACE "/usr/local/sbin/scancelld" "${CMAKE_INSTALL_FULL_SBINDIR}/scancelld" unit_text "${unit_text}")
string(REPLACE "/etc/scancell/" "${CMAKE_INSTALL_FULL_SYSCONFDIR}/scancell/" unit_text "${unit_text}")
file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/scancelld.service" "${unit_text}")
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/scancelld.service" DESTINATION lib/systemd/system)
