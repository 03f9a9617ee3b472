/* TEST DOUBLE of the Quanser message API (our own declaration). */
#ifndef HELI_TEST_DOUBLE_QUANSER_MESSAGES_H
#define HELI_TEST_DOUBLE_QUANSER_MESSAGES_H

#include <stddef.h>

#include "hil.h"

t_int msg_get_error_message(const char *locale, t_error error_code, char *buffer, size_t buffer_size);

#endif
